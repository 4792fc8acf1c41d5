#![no_main]
//! Policy files through `PolicyFile::load`, as `eval`, `compose` and `--init` read them.
mod common;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let bytes = common::file_bytes(data, knaf::POLICY_KIND, knaf::POLICY_VERSION);
    let path = common::scratch_file("policy.knaf", &bytes);
    if let Ok(p) = knaf::PolicyFile::load(&path) {
        // Whatever loads must be usable.
        let s = vec![0.5; p.model.state_dim()];
        let _ = p.model.value(&s);
        let _ = p.model.expansion().removal_costs();
    }
});
