//! Property tests on random networks: validity, determinism, pruning, and
//! the merge limit on adversarial hubs.

use cover_graph::{CommNetwork, EdgeList, PhysicalNetwork};
use cover_solver::{
    lower_bounds, pareto_check, prune, validate, CoverObjective, CoverProblem, CoverStrategy,
    MultiStart, MultiStartSettings, PairMerge, PaperGreedy, PaperGreedySettings,
};
use proptest::prelude::*;

mod common;
use common::networks;

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn paper_cover_is_valid_deterministic_and_prunes_cleanly((n, comm, phys, directed) in networks(199)) {
        let p = PhysicalNetwork::from_edges(n, &phys, directed).unwrap();
        let c = CommNetwork::from_edges(n, &comm).unwrap();
        let problem = CoverProblem::new(&p, &c).unwrap();
        for settings in [PaperGreedySettings::default(), PaperGreedySettings { phase1_only: true, ..Default::default() }] {
            let s = PaperGreedy::new(settings);
            let a = s.solve(&problem).unwrap();
            let b = s.solve(&problem).unwrap();
            prop_assert_eq!(a.cover.sets(), b.cover.sets());
            let v = validate(&problem, &a.cover);
            prop_assert!(v.is_empty(), "invalid: {:?}", v);
            let mut pruned = a.cover.clone();
            prune(&problem, &mut pruned);
            prop_assert!(validate(&problem, &pruned).is_empty());
            prop_assert!(pareto_check(&problem, &pruned).is_empty());
            for i in 0..n {
                prop_assert!(pruned.d(i) <= a.cover.d(i));
            }
        }
    }

    #[test]
    fn every_reported_move_is_improving_and_valid((n, comm, phys, directed) in networks(199)) {
        let p = PhysicalNetwork::from_edges(n, &phys, directed).unwrap();
        let c = CommNetwork::from_edges(n, &comm).unwrap();
        let problem = CoverProblem::new(&p, &c).unwrap();
        let cover = PaperGreedy::default().solve(&problem).unwrap().cover;
        for mv in pareto_check(&problem, &cover) {
            let mut sets = cover.sets().to_vec();
            match mv {
                cover_solver::ParetoMove::DeleteNode { set, node } => sets[set].retain(|&v| v != node),
                cover_solver::ParetoMove::DeleteSet { set, .. } => { sets.remove(set); }
            }
            let after = cover_solver::Cover::from_sets(n, sets).unwrap();
            prop_assert!(validate(&problem, &after).is_empty(), "{:?} breaks validity", mv);
            prop_assert!((0..n).all(|i| after.d(i) <= cover.d(i)));
            prop_assert!(after.total() < cover.total());
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    #[test]
    fn pair_merge_is_valid_deterministic_pareto_and_above_the_bounds((n, comm, phys, directed) in networks(199)) {
        let p = PhysicalNetwork::from_edges(n, &phys, directed).unwrap();
        let c = CommNetwork::from_edges(n, &comm).unwrap();
        let problem = CoverProblem::new(&p, &c).unwrap();
        let lb = lower_bounds(&problem);
        for objective in [CoverObjective::Total, CoverObjective::Max, CoverObjective::Mix(0.5)] {
            let s = PairMerge::with_objective(objective);
            let a = s.solve(&problem).unwrap();
            let b = s.solve(&problem).unwrap();
            prop_assert_eq!(a.cover.sets(), b.cover.sets());
            let v = validate(&problem, &a.cover);
            prop_assert!(v.is_empty(), "invalid: {:?}", v);
            prop_assert!(pareto_check(&problem, &a.cover).is_empty());
            for i in 0..n {
                prop_assert!(lb.basic[i] <= lb.improved[i]);
                prop_assert!(lb.improved[i] <= a.cover.d(i), "node {}: bound {} > D {}", i, lb.improved[i], a.cover.d(i));
            }
        }
        // the bounds hold for the paper's cover too
        let paper = PaperGreedy::default().solve(&problem).unwrap().cover;
        for i in 0..n {
            prop_assert!(lb.improved[i] <= paper.d(i));
        }
    }

}

/// `max_{j ∈ N_i} e_ij` by plain relaxation (Bellman-Ford over the
/// communication edges, entering a node outside `N_i ∪ {i}` costing 1).
fn extra_by_relaxation(p: &PhysicalNetwork, c: &CommNetwork, i: usize) -> usize {
    let n = p.nodes();
    let mut in_s = vec![false; n];
    in_s[i] = true;
    for &j in p.neighbors(i) {
        in_s[j as usize] = true;
    }
    let mut dist = vec![usize::MAX; n];
    dist[i] = 0;
    let mut changed = true;
    while changed {
        changed = false;
        for u in 0..n {
            if dist[u] == usize::MAX {
                continue;
            }
            for &v in c.neighbors(u) {
                let nd = dist[u] + usize::from(!in_s[v as usize]);
                if nd < dist[v as usize] {
                    dist[v as usize] = nd;
                    changed = true;
                }
            }
        }
    }
    p.neighbors(i)
        .iter()
        .map(|&j| dist[j as usize])
        .max()
        .unwrap_or(0)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn the_improved_bound_is_the_zero_one_shortest_path((n, comm, phys, directed) in networks(120)) {
        let p = PhysicalNetwork::from_edges(n, &phys, directed).unwrap();
        let c = CommNetwork::from_edges(n, &comm).unwrap();
        let lb = lower_bounds(&CoverProblem::new(&p, &c).unwrap());
        for i in 0..n {
            prop_assert_eq!(lb.basic[i], p.neighbors(i).len() + 1);
            prop_assert_eq!(lb.improved[i], lb.basic[i] + extra_by_relaxation(&p, &c, i), "node {}", i);
        }
        prop_assert_eq!(lb.improved_sum, lb.improved.iter().sum::<usize>());
        prop_assert_eq!(lb.improved_max, lb.improved.iter().copied().max().unwrap_or(0));
    }

    /// The same on long, thin communication networks (each node's parent
    /// among the four before it, a few extra edges), where physical
    /// neighbours are far apart and the searches meet in the middle.
    #[test]
    fn the_improved_bound_is_the_zero_one_shortest_path_between_far_nodes(
        n in 2usize..150,
        parents in proptest::collection::vec(0u32..4, 149),
        extra in proptest::collection::vec((0u32..150, 0u32..150), 0..12),
        phys in proptest::collection::vec((0u32..150, 0u32..150), 0..300),
        directed in any::<bool>(),
    ) {
        let inside = |&(a, b): &(u32, u32)| (a as usize) < n && (b as usize) < n && a != b;
        let mut comm: Vec<(u32, u32)> = (1..n as u32)
            .map(|k| (k, k - 1 - parents[k as usize - 1] % k.min(4)))
            .collect();
        comm.extend(extra.iter().copied().filter(inside));
        let phys: Vec<(u32, u32)> = phys.iter().copied().filter(inside).collect();
        let p = PhysicalNetwork::from_edges(n, &EdgeList { edges: phys }, directed).unwrap();
        let c = CommNetwork::from_edges(n, &EdgeList { edges: comm }).unwrap();
        let lb = lower_bounds(&CoverProblem::new(&p, &c).unwrap());
        for i in 0..n {
            prop_assert_eq!(lb.improved[i], lb.basic[i] + extra_by_relaxation(&p, &c, i), "node {}", i);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn a_budget_is_kept_whenever_the_worst_agent_objective_keeps_it((n, comm, phys, directed) in networks(80)) {
        let p = PhysicalNetwork::from_edges(n, &phys, directed).unwrap();
        let c = CommNetwork::from_edges(n, &comm).unwrap();
        let problem = CoverProblem::new(&p, &c).unwrap();
        // a budget: valid, deterministic, pruned; within it whenever the
        // worst-agent objective is, and no worse than the total objective
        // when that one fits the budget
        let run = |objective| PairMerge::with_objective(objective).solve(&problem).unwrap().cover;
        let (tot, mx) = (run(CoverObjective::Total), run(CoverObjective::Max));
        let worst = |c: &cover_solver::Cover| c.d_all().iter().copied().max().unwrap_or(0);
        for cap in [worst(&mx), worst(&tot)] {
            let a = run(CoverObjective::Budget(cap));
            let again = run(CoverObjective::Budget(cap));
            prop_assert_eq!(a.sets(), again.sets());
            let v = validate(&problem, &a);
            prop_assert!(v.is_empty(), "budget {}: invalid: {:?}", cap, v);
            prop_assert!(pareto_check(&problem, &a).is_empty());
            prop_assert!(worst(&a) <= cap, "budget {}: worst agent {}", cap, worst(&a));
            if worst(&tot) <= cap {
                prop_assert!(a.total() <= tot.total(), "budget {}: {} > {}", cap, a.total(), tot.total());
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn multi_start_is_valid_deterministic_and_never_worse_than_one_start((n, comm, phys, directed) in networks(90), seed in any::<u64>()) {
        let p = PhysicalNetwork::from_edges(n, &phys, directed).unwrap();
        let c = CommNetwork::from_edges(n, &comm).unwrap();
        let problem = CoverProblem::new(&p, &c).unwrap();
        let worst = |c: &cover_solver::Cover| c.d_all().iter().copied().max().unwrap_or(0);
        let one = PairMerge::default().solve(&problem).unwrap().cover;
        for objective in [CoverObjective::Total, CoverObjective::Max, CoverObjective::Budget(worst(&one))] {
            let inner = PairMerge::with_objective(objective);
            let single = inner.solve(&problem).unwrap().cover;
            let settings = MultiStartSettings { restarts: 4, seed, objective };
            let m = MultiStart::new(inner.clone(), settings.clone());
            let a = m.solve(&problem).unwrap();
            let b = m.solve(&problem).unwrap();
            prop_assert_eq!(a.cover.sets(), b.cover.sets());
            prop_assert_eq!(a.info.strategy.as_str(), "multi-start(pair-merge)");
            let v = validate(&problem, &a.cover);
            prop_assert!(v.is_empty(), "{:?}: invalid: {:?}", objective, v);
            // the phase-1 sets come back in the original labels too
            let phase1 = cover_solver::Cover::from_sets(n, a.info.phase1_sets.clone().unwrap()).unwrap();
            prop_assert!(validate(&problem, &phase1).is_empty());
            match objective {
                CoverObjective::Total => prop_assert!(a.cover.total() <= single.total()),
                CoverObjective::Max => prop_assert!(worst(&a.cover) <= worst(&single)),
                _ => {
                    prop_assert!(worst(&a.cover) <= worst(&one));
                    prop_assert!(a.cover.total() <= single.total());
                }
            }
            // no restarts: the inner strategy's own cover
            let zero = MultiStart::new(inner, MultiStartSettings { restarts: 0, ..settings });
            let z = zero.solve(&problem).unwrap().cover;
            prop_assert_eq!(z.sets(), single.sets());
        }
        // any strategy: the paper's too
        let paper = PaperGreedy::default().solve(&problem).unwrap().cover;
        let m = MultiStart::new(PaperGreedy::default(), MultiStartSettings { restarts: 4, seed, objective: CoverObjective::Total });
        let a = m.solve(&problem).unwrap();
        prop_assert_eq!(a.info.strategy.as_str(), "multi-start(paper)");
        prop_assert!(validate(&problem, &a.cover).is_empty());
        prop_assert!(a.cover.total() <= paper.total());
    }
}

/// `L` sets `{0, 1, k}` all sharing the pair `{0, 1}`: every subset of the
/// hub's sets qualifies for `M_0` (`2^L - L - 1` of them).
fn adversarial_hub(leaves: u32) -> (PhysicalNetwork, CommNetwork) {
    let n = leaves as usize + 2;
    let comm = EdgeList {
        edges: std::iter::once((0, 1))
            .chain((2..n as u32).map(|k| (0, k)))
            .collect(),
    };
    let phys = EdgeList {
        edges: (2..n as u32).flat_map(|k| [(0, k), (1, k)]).collect(),
    };
    (
        PhysicalNetwork::from_edges(n, &phys, true).unwrap(),
        CommNetwork::from_edges(n, &comm).unwrap(),
    )
}

#[test]
fn merge_limit_bounds_adversarial_hubs() {
    for (leaves, limit) in [(60u32, 4096usize), (200, 4096), (60, 10)] {
        let (p, c) = adversarial_hub(leaves);
        let problem = CoverProblem::new(&p, &c).unwrap();
        // the limit bounds the work (its speed is measured in bench-suite,
        // not asserted here): the hit is recorded and the cover stays valid
        let sol = PaperGreedy::new(PaperGreedySettings {
            merge_limit: limit,
            ..Default::default()
        })
        .solve(&problem)
        .unwrap();
        assert!(
            sol.info.merge_limit_hit.contains(&0),
            "hits: {:?}",
            sol.info.merge_limit_hit
        );
        assert!(validate(&problem, &sol.cover).is_empty());
    }
    // with few enough sets, no hit: 5 sets give 2^5 - 6 = 26 subsets
    let (p, c) = adversarial_hub(5);
    let problem = CoverProblem::new(&p, &c).unwrap();
    let sol = PaperGreedy::new(PaperGreedySettings {
        merge_limit: 26,
        ..Default::default()
    })
    .solve(&problem)
    .unwrap();
    assert!(sol.info.merge_limit_hit.is_empty());
    let sol = PaperGreedy::new(PaperGreedySettings {
        merge_limit: 25,
        ..Default::default()
    })
    .solve(&problem)
    .unwrap();
    assert_eq!(sol.info.merge_limit_hit, vec![0]);
}
