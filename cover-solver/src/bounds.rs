//! Lower bounds on the observer dimension of every valid cover.

use std::collections::VecDeque;

use rayon::prelude::*;

use crate::CoverProblem;

/// Agents per task of the improved bound's searches (a search costs from
/// a few nodes to thousands; chunks this small keep the threads even).
const BOUND_CHUNK: usize = 256;

/// One thread's scratch for the searches of [`lower_bounds`]: stamps
/// marked with the agent `i` whose search wrote them, so nothing is reset
/// between searches. A node's stamps and distance sit side by side (a
/// search reads them together for every edge it relaxes).
struct Scratch {
    slots: Vec<Slot>,
    dq: VecDeque<u32>,
}

/// One node's part of a [`Scratch`].
#[derive(Clone, Copy)]
struct Slot {
    /// `== i`: the node is in `N_i ∪ {i}`
    in_s: u32,
    /// `== i`: `dist` belongs to `i`'s search
    stamp: u32,
    dist: u32,
    /// `== i`: popped (its distance final) in `i`'s search
    expanded: u32,
}

impl Scratch {
    fn new(n: usize) -> Self {
        Scratch {
            slots: vec![
                Slot {
                    in_s: u32::MAX,
                    stamp: u32::MAX,
                    dist: u32::MAX,
                    expanded: u32::MAX,
                };
                n
            ],
            dq: VecDeque::new(),
        }
    }

    /// `max_{j ∈ N_i} e_ij`: a 0-1 BFS from `i` in which entering a node
    /// outside `S = N_i ∪ {i}` costs 1, stopped once every `j` is settled
    /// (the first pop of a node carries its final distance; later, stale
    /// pops are skipped).
    fn extra(&mut self, problem: &CoverProblem<'_>, i: usize) -> u32 {
        let (phys, comm) = (problem.physical(), problem.communication());
        let nb = phys.neighbors(i);
        let me = i as u32;
        let slots = &mut self.slots;
        slots[i].in_s = me;
        for &j in nb {
            slots[j as usize].in_s = me;
        }
        let mut remaining = nb.len();
        let mut extra = 0u32;
        if remaining == 0 {
            return 0;
        }
        let dq = &mut self.dq;
        dq.clear();
        dq.push_back(me);
        slots[i].stamp = me;
        slots[i].dist = 0;
        while let Some(u) = dq.pop_front() {
            let uu = u as usize;
            let su = &mut slots[uu];
            if su.expanded == me {
                continue;
            }
            su.expanded = me;
            let du = su.dist;
            if su.in_s == me && uu != i {
                extra = extra.max(du);
                remaining -= 1;
                if remaining == 0 {
                    break;
                }
            }
            for &v in comm.neighbors(uu) {
                let sv = &mut slots[v as usize];
                let w = u32::from(sv.in_s != me);
                let nd = du + w;
                if sv.stamp != me || nd < sv.dist {
                    sv.stamp = me;
                    sv.dist = nd;
                    if w == 0 {
                        dq.push_front(v);
                    } else {
                        dq.push_back(v);
                    }
                }
            }
        }
        extra
    }
}

/// Per-agent lower bounds on `D(P_i)` (in units of `n`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LowerBounds {
    /// `|N_i ∪ {i}|`.
    pub basic: Vec<usize>,
    /// `|N_i ∪ {i}| + max_{j ∈ N_i} e_ij`, where `e_ij` is the least number
    /// of nodes outside `N_i ∪ {i}` on any communication path from `i` to
    /// `j`.
    pub improved: Vec<usize>,
    /// `sum_i basic_i`.
    pub basic_sum: usize,
    /// `sum_i improved_i`.
    pub improved_sum: usize,
    /// `max_i basic_i`.
    pub basic_max: usize,
    /// `max_i improved_i`.
    pub improved_max: usize,
}

/// Lower bounds valid for every valid cover.
///
/// **Proof of the improved bound.** Let `S = N_i ∪ {i}`. Validity gives
/// `S ⊆ O(P_i)`, and for every `j ∈ N_i` some set of `P_i` contains both `i`
/// and `j` and is connected, so `O(P_i)` contains a communication path from
/// `i` to `j`, which has at least `e_ij` nodes outside `S`. Hence
/// `D(P_i) >= |O(P_i)| >= |S| + max_j e_ij`. `e_ij` is a 0-1 shortest path
/// (entering a node outside `S` costs 1), computed by a deque BFS that
/// stops when every `j` is settled.
///
/// # Example
/// ```
/// use cover_graph::{CommNetwork, EdgeList, PhysicalNetwork};
/// use cover_solver::{lower_bounds, CoverProblem};
/// // physical edge 0-2, communication path 0-1-2: node 1 must be in 0's sets
/// let p = PhysicalNetwork::from_edges(3, &EdgeList { edges: vec![(0, 2)] }, false).unwrap();
/// let c = CommNetwork::from_edges(3, &EdgeList { edges: vec![(0, 1), (1, 2)] }).unwrap();
/// let lb = lower_bounds(&CoverProblem::new(&p, &c).unwrap());
/// assert_eq!(lb.basic, vec![2, 1, 2]);
/// assert_eq!(lb.improved, vec![3, 1, 3]);
/// ```
pub fn lower_bounds(problem: &CoverProblem<'_>) -> LowerBounds {
    let (phys, n) = (problem.physical(), problem.nodes());
    let basic: Vec<usize> = (0..n).map(|i| phys.neighbors(i).len() + 1).collect();
    // one search per agent, independent: by chunks of agents on the thread
    // pool, each with its own scratch (the bounds do not depend on the
    // split)
    let mut improved = vec![0usize; n];
    improved
        .par_chunks_mut(BOUND_CHUNK)
        .enumerate()
        .for_each_init(
            || Scratch::new(n),
            |scratch, (c, out)| {
                for (k, b) in out.iter_mut().enumerate() {
                    let i = c * BOUND_CHUNK + k;
                    *b = basic[i] + scratch.extra(problem, i) as usize;
                }
            },
        );
    LowerBounds {
        basic_sum: basic.iter().sum(),
        improved_sum: improved.iter().sum(),
        basic_max: basic.iter().copied().max().unwrap_or(0),
        improved_max: improved.iter().copied().max().unwrap_or(0),
        basic,
        improved,
    }
}
