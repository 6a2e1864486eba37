//! The exact solver against brute force on tiny networks, and
//! bound ≤ optimum ≤ every strategy on small random networks.

use cover_graph::{induced_connected, BfsScratch, CommNetwork, EdgeList, PhysicalNetwork};
use cover_solver::{
    lower_bounds, prune, validate, Cover, CoverCost, CoverError, CoverObjective, CoverProblem,
    CoverStrategy, Exact, ExactSettings, PairMerge, PaperGreedy, PaperGreedySettings,
};
use proptest::prelude::*;

mod common;
use common::networks;

fn value(objective: CoverObjective, cover: &Cover, comm: &CommNetwork) -> f64 {
    CoverCost::of(cover, comm, 1).value(objective, cover.nodes())
}

/// The optimum over every family of connected sets (all `2^k` families of
/// the `k` connected sets), by exhaustion: independent of the exact
/// solver's candidate theory.
fn brute_force(problem: &CoverProblem<'_>, objective: CoverObjective) -> f64 {
    let n = problem.nodes();
    let comm = problem.communication();
    let mut connected_sets: Vec<Vec<u32>> = Vec::new();
    let mut scratch = BfsScratch::new(n);
    for mask in 1u32..(1 << n) {
        let set: Vec<u32> = (0..n as u32).filter(|&v| mask >> v & 1 == 1).collect();
        if induced_connected(comm, &set, None, &mut scratch) {
            connected_sets.push(set);
        }
    }
    let k = connected_sets.len();
    assert!(k <= 20, "brute force is for tiny networks");
    let mut best = f64::INFINITY;
    for fam in 1u32..(1 << k) {
        let sets: Vec<Vec<u32>> = (0..k)
            .filter(|&s| fam >> s & 1 == 1)
            .map(|s| connected_sets[s].clone())
            .collect();
        let cover = Cover::from_sets(n, sets).unwrap();
        if validate(problem, &cover).is_empty() {
            best = best.min(value(objective, &cover, comm));
        }
    }
    best
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn exact_equals_brute_force_on_tiny_networks((n, comm, phys, directed) in networks(4)) {
        let p = PhysicalNetwork::from_edges(n, &phys, directed).unwrap();
        let c = CommNetwork::from_edges(n, &comm).unwrap();
        let problem = CoverProblem::new(&p, &c).unwrap();
        for objective in [CoverObjective::Total, CoverObjective::Max, CoverObjective::Mix(0.5)] {
            let e = Exact::new(objective).search(&problem).unwrap();
            prop_assert!(e.optimal);
            prop_assert!(validate(&problem, &e.cover).is_empty());
            let brute = brute_force(&problem, objective);
            prop_assert!((e.value - brute).abs() < 1e-9, "{:?}: exact {} brute force {}", objective, e.value, brute);
        }
    }

    #[test]
    fn bound_optimum_and_strategies_are_ordered((n, comm, phys, directed) in networks(12)) {
        let p = PhysicalNetwork::from_edges(n, &phys, directed).unwrap();
        let c = CommNetwork::from_edges(n, &comm).unwrap();
        let problem = CoverProblem::new(&p, &c).unwrap();
        let lb = lower_bounds(&problem);
        let paper = PaperGreedy::default().solve(&problem).unwrap().cover;
        let mut pruned = paper.clone();
        prune(&problem, &mut pruned);
        let phase1 = PaperGreedy::new(PaperGreedySettings { phase1_only: true, ..Default::default() })
            .solve(&problem).unwrap().cover;
        for objective in [CoverObjective::Total, CoverObjective::Max] {
            let solution = Exact::new(objective).solve(&problem).unwrap();
            let again = Exact::new(objective).solve(&problem).unwrap();
            prop_assert_eq!(solution.cover.sets(), again.cover.sets());
            let opt = &solution.cover;
            prop_assert!(validate(&problem, opt).is_empty());
            let v = value(objective, opt, &c);
            let bound = match objective {
                CoverObjective::Total => lb.improved_sum,
                _ => lb.improved_max,
            } as f64;
            prop_assert!(bound <= v + 1e-9, "bound {} above the optimum {}", bound, v);
            let pm = PairMerge::with_objective(objective)
                .solve(&problem).unwrap().cover;
            for (name, cover) in [("paper", &paper), ("paper + prune", &pruned), ("phase 1", &phase1), ("pair-merge", &pm)] {
                let w = value(objective, cover, &c);
                prop_assert!(v <= w + 1e-9, "{:?}: {} ({}) beats the optimum ({})", objective, name, w, v);
            }
        }
    }
}

#[test]
fn exact_finds_the_paper_examples_optimum() {
    // two triangles joined by 2-3: the paper's cover {0,1,2},{3,4,5},{2,3}
    // costs 9 + 9 + 4 = 22 states (n = 1) and is optimal
    let edges = vec![(0, 1), (1, 2), (0, 2), (3, 4), (4, 5), (3, 5), (2, 3)];
    let p = PhysicalNetwork::from_edges(
        6,
        &EdgeList {
            edges: edges.clone(),
        },
        false,
    )
    .unwrap();
    let c = CommNetwork::from_edges(6, &EdgeList { edges }).unwrap();
    let problem = CoverProblem::new(&p, &c).unwrap();
    let e = Exact::default().search(&problem).unwrap();
    assert!(e.optimal);
    assert!((e.value - 22.0).abs() < 1e-9, "{}", e.value);
    assert_eq!(e.cover.sets(), &[vec![0, 1, 2], vec![2, 3], vec![3, 4, 5]]);
}

#[test]
fn exact_refuses_large_problems_and_reports_unproven_searches() {
    let n = 70;
    let edges: Vec<(u32, u32)> = (0..n as u32 - 1).map(|i| (i, i + 1)).collect();
    let p = PhysicalNetwork::from_edges(
        n,
        &EdgeList {
            edges: edges.clone(),
        },
        false,
    )
    .unwrap();
    let c = CommNetwork::from_edges(n, &EdgeList { edges }).unwrap();
    let problem = CoverProblem::new(&p, &c).unwrap();
    assert!(matches!(
        Exact::default().solve(&problem),
        Err(CoverError::TooLarge { nodes: 70, .. })
    ));
    // a search cut at once still returns a valid cover, marked unproven
    let pl: Vec<(u32, u32)> = (0..12u32).map(|i| (i, (i + 5) % 12)).collect();
    let cl: Vec<(u32, u32)> = (0..11u32).map(|i| (i, i + 1)).collect();
    let p = PhysicalNetwork::from_edges(12, &EdgeList { edges: pl }, false).unwrap();
    let c = CommNetwork::from_edges(12, &EdgeList { edges: cl }).unwrap();
    let problem = CoverProblem::new(&p, &c).unwrap();
    let cut = Exact {
        settings: ExactSettings {
            node_limit: 0,
            ..Default::default()
        },
    };
    let s = cut.search(&problem).unwrap();
    assert!(!s.optimal);
    assert!(validate(&problem, &s.cover).is_empty());
    // through the strategy trait: the same cover, its status in the info
    let sol = cut.solve(&problem).unwrap();
    assert_eq!(sol.info.proven_optimal, Some(false));
    assert_eq!(sol.cover.sets(), s.cover.sets());
}
