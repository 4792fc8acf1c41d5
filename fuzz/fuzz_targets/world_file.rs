#![no_main]
//! World files through `World::from_toml_str`, as every command reads them; a world that loads
//! is ray-cast once.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(w) = sim2d::World::from_toml_str(text, "fuzz.toml") {
        let _ = sim2d::Env::new(w, sim2d::EnvParams::default());
    }
});
