#![no_main]
//! Checkpoints through `Checkpoint::load`, as `--resume` reads them.
mod common;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let bytes = common::file_bytes(data, knaf::CHECKPOINT_KIND, knaf::CHECKPOINT_VERSION);
    let path = common::scratch_file("checkpoint.knaf", &bytes);
    if let Ok(c) = knaf::Checkpoint::load(&path) {
        let _ = c.health();
    }
});
