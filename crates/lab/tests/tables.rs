//! Table II's counting and text, on synthetic sets with known answers.

use lab::crossval::{Row, Table2, label, subsets};
use lab::{Protocol, report};

/// A set in which every cell scores 1000 except the listed (row label, world) cells.
fn set(misses: &[(&str, usize)]) -> Vec<Row> {
    subsets(4)
        .into_iter()
        .map(|subset| {
            let mut rewards = vec![1000.0; 4];
            for (l, w) in misses {
                if *l == label(&subset) {
                    rewards[*w] = 799.0;
                }
            }
            Row {
                subset,
                rewards,
                order: 10,
                compose_ms: 1.0,
            }
        })
        .collect()
}

fn protocol() -> Protocol {
    Protocol {
        steps: 1000,
        seed: 0,
    }
}

#[test]
fn subsets_of_four_come_in_the_papers_row_order() {
    let labels: Vec<String> = subsets(4).iter().map(|s| label(s)).collect();
    let paper: Vec<&str> = lab::paper::TABLE2.iter().map(|(l, _)| *l).collect();
    assert_eq!(labels, paper);
    assert_eq!(subsets(5).len(), 31);
}

#[test]
fn tables_count_the_cells_that_keep_their_components_skill() {
    // Set 0 misses two own cells and one foreign cell (2 is not in 1/3); set 1 misses 1/2/3/4
    // in Maze only.
    let t = Table2 {
        sets: vec![
            set(&[("1/4", 3), ("2/3/4", 1), ("1/3", 1)]),
            set(&[("1/2/3/4", 1)]),
        ],
        protocol: protocol(),
    };
    assert_eq!(t.cells(), 28);
    assert_eq!((t.skill_cells(0), t.skill_cells(1)), (26, 27));
    assert_eq!(t.kept_in_all_sets(), 25);
    assert_eq!(t.full_sets(), 1);
    let (md, csv, per) = report::table2(&t);
    // Both sets at 1000 in 25 own cells; pairs 26 + 27 = 53 of 56.
    assert!(md.contains("they contain): 25 of 28 cells"), "{md}");
    assert!(
        md.contains("counting each set's cells separately: 53 of 56"),
        "{md}"
    );
    assert!(
        md.contains("Per set: 26, 27 of 28 cells; 0 of 2 sets keep all 28"),
        "{md}"
    );
    assert!(md.contains("all four worlds in 1 of 2 sets"), "{md}");
    assert!(csv.starts_with("policy,round,maze,circuit2,circuit1\n"));
    assert!(csv.contains("\n1/4,1000,1000,1000,899.5\n"), "{csv}");
    let per = per.expect("two sets have a per-set table");
    assert_eq!(per.lines().count(), 1 + 2 * 15);
    assert!(per.contains("\n1,1/2/3/4,1000,799,1000,1000\n"), "{per}");
}

#[test]
fn a_perfect_test_is_the_protocols_length_not_1000() {
    // With 500-step tests, 500 is perfect: every cell of this set keeps its skill.
    let mut s = set(&[]);
    for r in &mut s {
        r.rewards = vec![500.0; 4];
    }
    let t = Table2 {
        sets: vec![s],
        protocol: Protocol {
            steps: 500,
            seed: 0,
        },
    };
    assert_eq!(t.skill_cells(0), 28);
    let t1000 = Table2 {
        protocol: protocol(),
        ..t
    };
    assert_eq!(t1000.skill_cells(0), 0);
}

#[test]
fn one_set_has_no_per_set_table_and_no_spread() {
    let t = Table2 {
        sets: vec![set(&[("1/2", 0)])],
        protocol: protocol(),
    };
    let (md, _, per) = report::table2(&t);
    assert!(per.is_none());
    assert!(!md.contains('±'), "{md}");
    assert!(md.contains("| 1/2 | 799 (1000) |"), "{md}");
}
