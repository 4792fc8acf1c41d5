//! Regression test: a Cholesky factorisation that fails is reported as
//! `Error::NotPositiveDefinite` with the order, the pivot and the jitter (it used to be an
//! `InvalidParameter { what: "jitter" }`, as if the jitter were out of range).

use rkhs::{Error, Expansion, Gaussian, KompParams, SparseExpansion};

/// Two copies of one atom: with a jitter below the rounding of 1, G = [[1, 1], [1, 1]].
fn twins() -> Expansion {
    let mut f = Expansion::new(Gaussian::isotropic(2, 1.0).unwrap(), 1).unwrap();
    f.push(&[0.5, 0.5], &[1.0]);
    f.push(&[0.5, 0.5], &[2.0]);
    f
}

#[test]
fn from_expansion_reports_a_not_positive_definite_gram_matrix() {
    let tiny = KompParams::default().jitter(1e-300);
    let err = SparseExpansion::from_expansion(twins(), tiny).unwrap_err();
    match &err {
        &Error::NotPositiveDefinite {
            atoms,
            pivot,
            jitter,
        } => assert_eq!((atoms, pivot, jitter), (2, 1, 1e-300)),
        other => panic!("expected NotPositiveDefinite, got {other:?}"),
    }
    let msg = err.to_string();
    assert!(msg.contains("2 atoms") && msg.contains("jitter"), "{msg}");
    // A usable jitter separates the twins.
    assert!(SparseExpansion::from_expansion(twins(), KompParams::default()).is_ok());
}

#[test]
fn refresh_reports_it_and_keeps_the_model_usable() {
    let tiny = KompParams::default().jitter(1e-300);
    let mut s = SparseExpansion::new(Gaussian::isotropic(2, 1.0).unwrap(), 1, tiny).unwrap();
    s.push(&[0.5, 0.5], &[1.0]);
    s.push(&[0.5, 0.5], &[2.0]);
    assert!(matches!(
        s.refresh(),
        Err(Error::NotPositiveDefinite { atoms: 2, .. })
    ));
    assert!(matches!(
        s.fresh_inverse_gram(),
        Err(Error::NotPositiveDefinite { atoms: 2, .. })
    ));
    assert!((s.eval(&[0.5, 0.5])[0] - 3.0).abs() < 1e-12);
}
