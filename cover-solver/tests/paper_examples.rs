//! The paper's small examples (1-based in the paper, 0-based here).

mod common;

use common::one_based;
use cover_solver::{
    pareto_check, validate, CoverProblem, CoverStrategy, PaperGreedy, PaperGreedySettings,
};

fn solve(p: &cover_graph::PhysicalNetwork, c: &cover_graph::CommNetwork) -> Vec<Vec<u32>> {
    let problem = CoverProblem::new(p, c).unwrap();
    let sol = PaperGreedy::default().solve(&problem).unwrap();
    assert!(validate(&problem, &sol.cover).is_empty());
    assert!(pareto_check(&problem, &sol.cover).is_empty());
    sol.cover.sets().to_vec()
}

#[test]
fn two_triangles_joined_by_an_edge() {
    let e = [(1, 2), (2, 3), (1, 3), (4, 5), (5, 6), (4, 6), (3, 4)];
    let (p, c) = one_based(6, &e, &e, false);
    assert_eq!(
        solve(&p, &c),
        vec![vec![0, 1, 2], vec![3, 4, 5], vec![2, 3]]
    );
}

#[test]
fn star() {
    let e: Vec<(u32, u32)> = (2..=9).map(|k| (1, k)).collect();
    let (p, c) = one_based(9, &e, &e, false);
    let expect: Vec<Vec<u32>> = (1..9).map(|k| vec![0, k]).collect();
    assert_eq!(solve(&p, &c), expect);
}

#[test]
fn two_cliques_over_two_paths() {
    let mut phys = Vec::new();
    for base in [0u32, 4] {
        for a in 1..=4 {
            for b in a + 1..=4 {
                phys.push((base + a, base + b));
            }
        }
    }
    phys.push((3, 5));
    let comm = [(1, 2), (2, 3), (3, 4), (5, 6), (6, 7), (7, 8), (3, 5)];
    let (p, c) = one_based(8, &phys, &comm, false);
    assert_eq!(
        solve(&p, &c),
        vec![vec![0, 1, 2, 3], vec![4, 5, 6, 7], vec![2, 4]]
    );
}

#[test]
fn phase1_only_keeps_the_unmerged_sets() {
    // two overlapping sets around node 1 on a path 0-1-2-3 whose physical
    // network asks node 0 for {1, 2} and node 3 for {1, 2}
    let comm = [(1, 2), (2, 3), (3, 4)];
    let phys = [(2, 1), (3, 1), (2, 4), (3, 4)];
    let (p, c) = one_based(4, &phys, &comm, true);
    let problem = CoverProblem::new(&p, &c).unwrap();
    let only1 = PaperGreedy::new(PaperGreedySettings {
        phase1_only: true,
        ..Default::default()
    })
    .solve(&problem)
    .unwrap();
    let merged = PaperGreedy::default().solve(&problem).unwrap();
    assert_eq!(only1.cover.sets(), &[vec![0, 1, 2], vec![1, 2, 3]]);
    assert_eq!(merged.cover.sets(), &[vec![0, 1, 2, 3]]);
    assert!(validate(&problem, &only1.cover).is_empty());
    assert!(validate(&problem, &merged.cover).is_empty());
}
