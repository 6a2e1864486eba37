//! The checks of a cover (`validate`, `pareto_check`, the message count)
//! against plain reference implementations of MODEL.md §2, written here
//! from the definitions alone, on random covers: the paper's cover with
//! random edits, valid ones (grown sets, extra sets: many improving moves)
//! and, for `validate`, edits that may break validity.

use std::collections::{BTreeSet, VecDeque};

use cover_graph::{CommNetwork, PhysicalNetwork};
use cover_solver::{
    pareto_check, validate, Cover, CoverCost, CoverJob, CoverProblem, CoverStrategy, PaperGreedy,
    ParetoMove, Violation,
};
use proptest::prelude::*;

mod common;
use common::networks;

/// Whether `set` induces a connected subgraph of `comm` (an empty set
/// does; a node beyond the network makes it not connected).
fn connected(comm: &CommNetwork, set: &[u32]) -> bool {
    let n = comm.nodes();
    if set.iter().any(|&v| v as usize >= n) {
        return false;
    }
    let inside: BTreeSet<u32> = set.iter().copied().collect();
    let Some(&first) = inside.iter().next() else {
        return true;
    };
    let mut seen = BTreeSet::from([first]);
    let mut queue = VecDeque::from([first]);
    while let Some(u) = queue.pop_front() {
        for &v in comm.neighbors(u as usize) {
            if inside.contains(&v) && seen.insert(v) {
                queue.push_back(v);
            }
        }
    }
    seen.len() == inside.len()
}

/// MODEL.md §2's three conditions, violations in `validate`'s order.
fn reference_violations(p: &PhysicalNetwork, c: &CommNetwork, sets: &[Vec<u32>]) -> Vec<Violation> {
    let n = p.nodes();
    let holds = |i: u32| sets.iter().filter(move |s| s.contains(&i));
    let mut out: Vec<Violation> = (0..n as u32)
        .filter(|&i| holds(i).next().is_none())
        .map(|node| Violation::Uncovered { node })
        .collect();
    for (set, s) in sets.iter().enumerate() {
        if !connected(c, s) {
            out.push(Violation::Disconnected { set });
        }
    }
    for i in 0..n as u32 {
        let seen: BTreeSet<u32> = holds(i).flatten().copied().collect();
        for &j in p.neighbors(i as usize) {
            if !seen.contains(&j) {
                out.push(Violation::MissingNeighbor {
                    node: i,
                    neighbor: j,
                });
            }
        }
    }
    out
}

/// Every improving move of MODEL.md §2 on a valid cover, in
/// `pareto_check`'s order: a node deletion is improving when the cover
/// stays valid (it lowers the `D` of every member of the set and raises
/// none); a set inside another (the lowest such id) can always go.
fn reference_moves(p: &PhysicalNetwork, c: &CommNetwork, sets: &[Vec<u32>]) -> Vec<ParetoMove> {
    let mut out = Vec::new();
    for (set, s) in sets.iter().enumerate() {
        if s.len() >= 2 {
            for &node in s {
                let mut after = sets.to_vec();
                after[set].retain(|&v| v != node);
                if reference_violations(p, c, &after).is_empty() {
                    out.push(ParetoMove::DeleteNode { set, node });
                }
            }
        }
        let within = |q: &Vec<u32>| s.iter().all(|v| q.contains(v));
        if let Some(superset) = (!s.is_empty())
            .then(|| (0..sets.len()).find(|&q| q != set && within(&sets[q])))
            .flatten()
        {
            out.push(ParetoMove::DeleteSet { set, superset });
        }
    }
    out
}

/// Messages per observer step: per set, the communication edges inside it.
fn reference_messages(c: &CommNetwork, sets: &[Vec<u32>]) -> usize {
    sets.iter()
        .map(|s| {
            c.edges()
                .iter()
                .filter(|(u, v)| s.contains(u) && s.contains(v))
                .count()
        })
        .sum()
}

/// One random edit of a cover, by `(kind, a, b)`: 0 grows set `a` by a
/// communication neighbour of one of its members, 1 adds the path of
/// communication edges from node `a` to node `b` as a new set (both keep
/// the cover valid), 2 deletes a node from a set (which may not).
fn edit(c: &CommNetwork, sets: &mut Vec<Vec<u32>>, (kind, a, b): (u8, usize, usize)) {
    let n = c.nodes();
    match kind % 3 {
        0 => {
            let p = a % sets.len();
            let Some(&u) = sets[p].get(b % sets[p].len().max(1)) else {
                return;
            };
            let nb = c.neighbors(u as usize);
            if let Some(&v) = nb.get(a % nb.len().max(1)) {
                if !sets[p].contains(&v) {
                    sets[p].push(v);
                    sets[p].sort_unstable();
                }
            }
        }
        1 => {
            let (from, to) = ((a % n) as u32, (b % n) as u32);
            let mut parent = vec![u32::MAX; n];
            parent[from as usize] = from;
            let mut queue = VecDeque::from([from]);
            while let Some(u) = queue.pop_front() {
                for &v in c.neighbors(u as usize) {
                    if parent[v as usize] == u32::MAX {
                        parent[v as usize] = u;
                        queue.push_back(v);
                    }
                }
            }
            let mut path = vec![to];
            while *path.last().unwrap() != from {
                path.push(parent[*path.last().unwrap() as usize]);
            }
            path.sort_unstable();
            sets.push(path);
        }
        _ => {
            let p = a % sets.len();
            if sets[p].len() >= 2 {
                let k = b % sets[p].len();
                sets[p].remove(k);
            }
        }
    }
}

fn edits() -> impl Strategy<Value = Vec<(u8, usize, usize)>> {
    proptest::collection::vec((any::<u8>(), any::<usize>(), any::<usize>()), 0..12)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn the_checks_agree_with_the_definitions(
        (n, comm, phys, directed) in networks(40),
        changes in edits(),
    ) {
        let p = PhysicalNetwork::from_edges(n, &phys, directed).unwrap();
        let c = CommNetwork::from_edges(n, &comm).unwrap();
        let problem = CoverProblem::new(&p, &c).unwrap();
        let mut sets = PaperGreedy::default().solve(&problem).unwrap().cover.sets().to_vec();
        // the whole job's count (by chunks on the pool) on the paper's cover
        let report = CoverJob::default().run(&problem, &|_| {}).unwrap();
        prop_assert_eq!(&report.sets, &sets);
        prop_assert_eq!(report.messages, reference_messages(&c, &sets));
        let mut valid_sets = sets.clone();
        for &e in &changes {
            edit(&c, &mut sets, e);
            if e.0 % 3 != 2 {
                edit(&c, &mut valid_sets, e);
            }
        }
        for s in [&sets, &valid_sets] {
            let cover = Cover::from_sets(n, s.clone()).unwrap();
            prop_assert_eq!(validate(&problem, &cover), reference_violations(&p, &c, s));
            prop_assert_eq!(CoverCost::of(&cover, &c, 1).messages, reference_messages(&c, s));
        }
        let cover = Cover::from_sets(n, valid_sets.clone()).unwrap();
        prop_assert!(validate(&problem, &cover).is_empty());
        prop_assert_eq!(pareto_check(&problem, &cover), reference_moves(&p, &c, &valid_sets));
    }
}
