#![no_main]
//! Training configs through `TrainConfig::load`, as `train --config` reads them.
mod common;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = common::scratch("config.toml");
    std::fs::write(&path, data).expect("scratch file");
    if let Ok(c) = knaf::TrainConfig::load(&path) {
        let _ = c.sim.params(0);
    }
});
