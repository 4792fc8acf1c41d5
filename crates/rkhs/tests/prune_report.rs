//! What a prune reports: the stable ids of the atoms it removed (replayed on a caller-side
//! list, and checked against the naive KOMP), and `kept_new` for a plain prune. Regression
//! tests for a prune that said how many atoms went but not which, and whose `kept_new` was
//! always false for `prune`.

mod common;

use common::*;
use rand::Rng;
use rkhs::{KompParams, SparseExpansion};

const JITTER: f64 = 1e-9;

fn params() -> KompParams {
    KompParams::default().jitter(JITTER).refresh_interval(None)
}

/// A caller's own list of (id, atom), kept in step with the expansion through the reported ids.
struct Mirror(Vec<(u64, Vec<f64>)>);

impl Mirror {
    /// Removes the reported ids, each of which must be in the list exactly once.
    fn remove(&mut self, ids: &[u64]) -> Vec<Vec<f64>> {
        ids.iter()
            .map(|id| {
                let at = self.0.iter().position(|(i, _)| i == id);
                let at = at.unwrap_or_else(|| panic!("removed id {id} is not in the list"));
                self.0.remove(at).1
            })
            .collect()
    }

    /// The list equals the expansion: same atoms under the same ids, in the expansion's slots.
    fn assert_matches(&self, s: &SparseExpansion) {
        assert_eq!(
            self.0.len(),
            s.len(),
            "the list and the expansion differ in length"
        );
        assert_eq!(s.atom_ids().len(), s.len());
        for (n, &id) in s.atom_ids().iter().enumerate() {
            let mine = self.0.iter().find(|(i, _)| *i == id);
            let (_, atom) = mine.unwrap_or_else(|| panic!("slot {n} holds id {id}, not in list"));
            assert_eq!(
                atom.as_slice(),
                s.atom(n),
                "slot {n} (id {id}) holds another atom"
            );
        }
    }
}

#[test]
fn removed_ids_replayed_on_a_caller_list_give_the_expansion() {
    let d = 3;
    let f = random_expansion(5, 12, d, 2, 0.8, 2.0);
    let mut s = SparseExpansion::from_expansion(f.clone(), params()).unwrap();
    // After from_expansion the ids are the slots.
    let mut mirror = Mirror(
        (0..f.len())
            .map(|n| (n as u64, f.atom(n).to_vec()))
            .collect(),
    );
    mirror.assert_matches(&s);
    let mut r = rng(17);
    let (mut dropped_at_once, mut removed_old) = (0, 0);
    for t in 0..600 {
        let eps = [0.0, 0.02, 0.2, 1.0][t % 4];
        if t % 50 == 49 {
            let report = s.prune(eps);
            assert_eq!(report.removed, s.last_removed().len());
            mirror.remove(s.last_removed());
        } else {
            // Near an existing atom half the time, so that old atoms get absorbed too.
            let x: Vec<f64> = if t % 2 == 0 && !s.is_empty() {
                let n = r.random_range(0..s.len());
                s.atom(n)
                    .iter()
                    .map(|v| v + r.random_range(-0.05..0.05))
                    .collect()
            } else {
                (0..d).map(|_| r.random_range(-2.0..2.0)).collect()
            };
            let w = [r.random_range(-1.0..1.0), r.random_range(-1.0..1.0)];
            let id = s.next_atom_id();
            mirror.0.push((id, x.clone()));
            let report = s.append_and_prune(&x, &w, eps);
            assert_eq!(s.next_atom_id(), id + 1, "every append uses one id");
            assert_eq!(report.removed, s.last_removed().len());
            assert_eq!(report.kept_new, s.atom_ids().contains(&id));
            assert_eq!(report.kept_new, !s.last_removed().contains(&id));
            if s.last_removed().first() == Some(&id) {
                dropped_at_once += 1;
            }
            removed_old += s.last_removed().iter().filter(|&&i| i != id).count();
            mirror.remove(s.last_removed());
        }
        mirror.assert_matches(&s);
    }
    // The stream exercises both ways atoms go.
    assert!(dropped_at_once > 50, "dropped at once: {dropped_at_once}");
    assert!(removed_old > 50, "old atoms removed: {removed_old}");
}

#[test]
fn removed_ids_are_the_atoms_the_naive_komp_removes_in_order() {
    for seed in 0..20 {
        let n = 5 + (seed as usize * 7) % 30;
        let f = random_expansion(seed, n, 2, 2, 0.8, 2.0);
        let eps = 0.1 * (1 + seed % 10) as f64;
        let mut reference = f.clone();
        let (removed_ref, _) = naive_prune(&mut reference, eps, JITTER);
        let mut s = SparseExpansion::from_expansion(f.clone(), params()).unwrap();
        s.prune(eps);
        let removed: Vec<Vec<f64>> = s
            .last_removed()
            .iter()
            .map(|&id| f.atom(id as usize).to_vec())
            .collect();
        assert_eq!(removed, removed_ref, "seed {seed}");
    }
}

#[test]
fn append_and_prune_reports_the_new_atom_first_when_it_is_dropped_at_once() {
    let kernel = rkhs::Gaussian::isotropic(2, 1.0).unwrap();
    let mut s = SparseExpansion::new(kernel, 1, params()).unwrap();
    s.append_and_prune(&[0.0, 0.0], &[3.0], 0.1);
    s.append_and_prune(&[2.0, 0.0], &[3.0], 0.1);
    assert_eq!(s.atom_ids(), &[0, 1]);
    // A small weight next to atom 0: absorbed at once.
    let r = s.append_and_prune(&[0.01, 0.0], &[0.1], 0.1);
    assert_eq!((r.removed, r.kept_new), (1, false));
    assert_eq!(s.last_removed(), &[2]);
    assert_eq!(s.atom_ids(), &[0, 1]);
    // A prune that removes nothing reports nothing.
    s.prune(0.0);
    assert!(s.last_removed().is_empty());
}

#[test]
fn plain_prune_reports_whether_the_newest_atom_survived() {
    // After from_expansion the newest atom is the last one; compare with the naive KOMP.
    let mut survived = [0, 0];
    for seed in 0..30 {
        let n = 2 + seed as usize % 20;
        let f = random_expansion(100 + seed, n, 2, 1, 0.8, 2.0);
        let eps = 0.05 * (1 + seed % 12) as f64;
        let mut reference = f.clone();
        let (removed_ref, _) = naive_prune(&mut reference, eps, JITTER);
        let newest = f.atom(n - 1).to_vec();
        let mut s = SparseExpansion::from_expansion(f, params()).unwrap();
        let report = s.prune(eps);
        assert_eq!(
            report.kept_new,
            !removed_ref.contains(&newest),
            "seed {seed}"
        );
        survived[usize::from(report.kept_new)] += 1;
    }
    assert!(
        survived[0] > 0 && survived[1] > 0,
        "both outcomes: {survived:?}"
    );

    // After appends: the newest is the last appended, wherever it sits.
    let kernel = rkhs::Gaussian::isotropic(1, 0.5).unwrap();
    let mut s = SparseExpansion::new(kernel, 1, params()).unwrap();
    assert!(!s.prune(1.0).kept_new, "no atoms: nothing newest to keep");
    for (i, w) in [1.0, -2.0, 3.0].into_iter().enumerate() {
        s.append_and_prune(&[i as f64 * 3.0], &[w], 0.0);
    }
    let r = s.prune(0.0);
    assert_eq!((r.removed, r.kept_new), (0, true));
    // Budget for the cheapest atom only (squared weight 1, the first one): the newest stays.
    let r = s.prune(1.5);
    assert_eq!((r.removed, r.kept_new), (1, true));
    assert_eq!(s.last_removed(), &[0]);
    // Now the newest atom (weight 3) is in slot 0; a budget below its cost 9 keeps it.
    assert_eq!(s.atom_id(0), 2);
    let r = s.prune(8.0);
    assert_eq!((r.removed, r.kept_new), (1, true));
    assert_eq!(s.last_removed(), &[1]);
    let r = s.prune(10.0);
    assert_eq!((r.removed, r.kept_new), (1, false));
    // The newest atom is gone: later prunes report false even with atoms left.
    s.append_and_prune(&[10.0], &[5.0], 0.0);
    s.append_and_prune(&[10.001], &[0.001], 0.01);
    assert_eq!(s.len(), 1);
    assert!(!s.prune(0.0).kept_new);
}
