//! Lower bounds on the observer dimension of every valid cover.

use rayon::prelude::*;

use crate::CoverProblem;

/// Agents per task of the improved bound's searches (a search costs from
/// a few nodes to thousands; chunks this small keep the threads even).
const BOUND_CHUNK: usize = 256;

/// One thread's scratch for the searches of [`lower_bounds`]: stamps
/// marked with the agent `i` whose search wrote them, so nothing is reset
/// between searches.
struct Scratch {
    slots: Vec<Slot>,
    /// the nodes of the level being searched (a stack)
    level: Vec<u32>,
    /// the nodes found at the next level
    next: Vec<u32>,
}

/// One node's part of a [`Scratch`].
#[derive(Clone, Copy)]
struct Slot {
    /// `== i`: the node is in `N_i ∪ {i}`
    in_s: u32,
    /// `== i`: found (its distance final) in `i`'s search
    seen: u32,
}

impl Scratch {
    fn new(n: usize) -> Self {
        Scratch {
            slots: vec![
                Slot {
                    in_s: u32::MAX,
                    seen: u32::MAX,
                };
                n
            ],
            level: Vec::new(),
            next: Vec::new(),
        }
    }

    /// `max_{j ∈ N_i} e_ij`: a 0-1 shortest-path search from `i` in which
    /// entering a node outside `S = N_i ∪ {i}` costs 1, level by level.
    /// Level `d` is closed under edges into `S` (cost 0) before level
    /// `d + 1` (the nodes outside `S` next to level `d`) is opened, so a
    /// node's distance is final when it is first found: every node is
    /// found once, and the search stops when the last `j` is found.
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
        if remaining == 0 {
            return 0;
        }
        let (level, next) = (&mut self.level, &mut self.next);
        level.clear();
        next.clear();
        level.push(me);
        slots[i].seen = me;
        let (mut d, mut extra) = (0u32, 0u32);
        loop {
            while let Some(u) = level.pop() {
                for &v in comm.neighbors(u as usize) {
                    let sv = &mut slots[v as usize];
                    if sv.seen == me {
                        continue;
                    }
                    sv.seen = me;
                    if sv.in_s == me {
                        extra = d;
                        remaining -= 1;
                        if remaining == 0 {
                            return d;
                        }
                        level.push(v);
                    } else {
                        next.push(v);
                    }
                }
            }
            if next.is_empty() {
                // some j cannot be reached: the bound is over those found
                return extra;
            }
            std::mem::swap(level, next);
            d += 1;
        }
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
