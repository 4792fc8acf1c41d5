#![no_main]
//! Training configs through `TrainConfig::load`, as `train --config` reads them.
mod common;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = common::scratch_file("config.toml", data);
    if let Ok(c) = knaf::TrainConfig::load(&path) {
        let _ = c.sim.params(0);
    }
});
