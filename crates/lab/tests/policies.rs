//! Policy sets: composing files carries the provenance, and a set whose policies disagree on
//! simulator settings is refused with the policy and the keys named.

mod common;

use common::{config, job, round, scratch};
use compose::ComposeOptions;
use knaf::PolicyFile;
use lab::{MethodName, Start};

#[test]
fn a_set_that_disagrees_on_simulator_settings_is_refused_naming_what_differs() {
    let dir = scratch("policies", "mismatch");
    let out = lab::train(
        job(&round(), &dir, config(1_000), Start::Fresh),
        &mut knaf::Silent,
    )
    .unwrap();
    let a = PolicyFile::load(&out.job.dir.policy()).unwrap();
    let mut b = a.clone();
    b.provenance.sim.range_noise = 0.02;
    let labels = vec!["a.knaf".to_string(), "b.knaf".to_string()];
    let opts = ComposeOptions::default();

    let same = lab::compose_policies(&[a.clone(), a.clone()], &labels, &opts).unwrap();
    assert_eq!(same.provenance.source, "a.knaf + b.knaf");
    assert_eq!(same.provenance.sim, a.provenance.sim);

    let e = lab::compose_policies(&[a.clone(), b.clone()], &labels, &opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("b.knaf") && e.contains("a.knaf"), "{e}");
    assert!(e.contains("range_noise = 0.0 vs 0.02"), "{e}");
    // The run-time controllers of a set are checked as well.
    let files = [a, b];
    let e = lab::heldout::test_policies(
        &lab::heldout::Benchmark {
            worlds: Vec::new(),
            conditions: lab::heldout::CONDITIONS.to_vec(),
            protocol: lab::Protocol::default(),
        },
        &files,
        &labels,
        &[MethodName::Mixture],
        false,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("range_noise"), "{e}");
    // Two policies under one name would share the tables' rows.
    let e = lab::heldout::test_policies(
        &lab::heldout::Benchmark {
            worlds: Vec::new(),
            conditions: lab::heldout::CONDITIONS.to_vec(),
            protocol: lab::Protocol::default(),
        },
        &[files[0].clone(), files[0].clone()],
        &["a".to_string(), "a".to_string()],
        &[],
        false,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("\"a\" names policies 1 and 2"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn method_names_parse_as_the_cli_and_python_spell_them() {
    for m in MethodName::ALL {
        assert_eq!(m.name().parse::<MethodName>().unwrap(), *m);
    }
    let e = "average".parse::<MethodName>().unwrap_err().to_string();
    assert!(e.contains("unknown compose method \"average\""), "{e}");
    assert!(e.contains("blend") && e.contains("least-squares"), "{e}");
    let e = lab::CombineSpec {
        method: MethodName::Switching,
        ..Default::default()
    }
    .merge()
    .unwrap_err()
    .to_string();
    assert!(e.contains("switching does not merge"), "{e}");
}

/// A composite written over one of its inputs would destroy it: refused, naming both, however
/// the path is spelled; another output loads the inputs.
#[test]
fn an_output_that_would_replace_an_input_policy_is_refused() {
    let dir = scratch("policies", "overwrite");
    let out = lab::train(
        job(&round(), &dir, config(1_000), Start::Fresh),
        &mut knaf::Silent,
    )
    .unwrap();
    let input = out.job.dir.policy();
    let other = dir.join("other.knaf");
    std::fs::copy(&input, &other).unwrap();
    let inputs = vec![other.clone(), input.clone()];
    let before = std::fs::read(&input).unwrap();
    let spelled = dir.join(".").join("policy.knaf");
    for target in [input.clone(), spelled] {
        let e = lab::policies::load_inputs(&inputs, &target)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("would replace the input policy")
                && e.contains(&input.display().to_string()),
            "{e}"
        );
    }
    assert_eq!(std::fs::read(&input).unwrap(), before);
    let (files, _) = lab::policies::load_inputs(&inputs, &dir.join("composite.knaf")).unwrap();
    assert_eq!(files.len(), 2);
}
