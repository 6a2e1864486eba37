//! Lower bounds on the observer dimension of every valid cover.

use rayon::prelude::*;

use cover_graph::CommNetwork;

use crate::CoverProblem;

/// Agents per task of the improved bound's searches (a search costs from
/// a few nodes to thousands; chunks this small keep the threads even).
const BOUND_CHUNK: usize = 256;

/// One thread's scratch for the searches of [`lower_bounds`]: stamps
/// marked with the agent `i` whose search wrote them (and, for the
/// searches back from a far `j`, with a counter), so nothing is reset
/// between searches.
struct Scratch {
    slots: Vec<Slot>,
    /// the stamp of the current backward search
    back: u32,
    forward: Side,
    backward: Side,
}

/// One node's part of a [`Scratch`].
#[derive(Clone, Copy)]
struct Slot {
    /// `== i`: the node is in `N_i ∪ {i}`
    in_s: u32,
    /// `== i`: found (its distance final) in `i`'s search
    seen: u32,
    /// its distance from `i` (nodes outside `N_i ∪ {i}` on the way)
    dist: u32,
    /// `== back`: found by the current backward search
    back_seen: u32,
    /// its distance from that search's `j`
    back_dist: u32,
}

/// The state of one direction of a search between whole levels.
#[derive(Default)]
struct Side {
    /// the nodes of the level being closed (a stack)
    level: Vec<u32>,
    /// the nodes found for the next level: outside `N_i ∪ {i}`, each one
    /// step of cost 1 from the last closed level
    next: Vec<u32>,
    /// the last closed level
    d: u32,
}

/// Which direction a [`Side`] searches in.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Dir {
    Forward,
    Backward,
}

impl Scratch {
    fn new(n: usize) -> Self {
        Scratch {
            slots: vec![
                Slot {
                    in_s: u32::MAX,
                    seen: u32::MAX,
                    dist: 0,
                    back_seen: 0,
                    back_dist: 0,
                };
                n
            ],
            back: 0,
            forward: Side::default(),
            backward: Side::default(),
        }
    }

    /// `max_{j ∈ N_i} e_ij`: 0-1 shortest paths from `i` in which entering
    /// a node outside `S = N_i ∪ {i}` costs 1, level by level. Level `d`
    /// is closed under edges into `S` (cost 0) before level `d + 1` (the
    /// nodes outside `S` next to level `d`) is opened, so a node's
    /// distance is final when it is first found. The search from `i` is
    /// shared by every `j`; a `j` it has not reached is met in the middle
    /// by a search back from `j` ([`Scratch::meet`]).
    fn extra(&mut self, problem: &CoverProblem<'_>, i: usize) -> u32 {
        let (phys, comm) = (problem.physical(), problem.communication());
        let me = i as u32;
        self.slots[i].in_s = me;
        for &j in phys.neighbors(i) {
            self.slots[j as usize].in_s = me;
        }
        self.forward.level.clear();
        self.forward.next.clear();
        self.forward.d = 0;
        self.forward.level.push(me);
        self.slots[i].seen = me;
        self.slots[i].dist = 0;
        self.close(comm, me, Dir::Forward);
        let mut extra = 0;
        for &j in phys.neighbors(i) {
            let slot = self.slots[j as usize];
            let e = if slot.seen == me {
                Some(slot.dist)
            } else {
                self.meet(comm, me, j)
            };
            // a j that cannot be reached: the bound is over those found
            extra = extra.max(e.unwrap_or(0));
        }
        extra
    }

    /// `e_ij` for a `j` the search from `i` has not reached: a search back
    /// from `j` (the same costs: a path's cost is the number of its nodes
    /// outside `S`, counted from either end), growing the side with the
    /// smaller next level. With the sides closed at levels `a` and `b`, a
    /// node found by both with distances `f` and `g` joins a path of cost
    /// `f + g - w` (`w` = 1 outside `S`), and no path costs less than
    /// `a + b + 1` that the two have not found (bidirectional Dijkstra on
    /// the edge costs `w(u) + w(v)`, twice the node costs: its criterion
    /// `top_f + top_b >= best` with `top = 2 level + 1`).
    fn meet(&mut self, comm: &CommNetwork, me: u32, j: u32) -> Option<u32> {
        self.back = self.back.wrapping_add(1);
        if self.back == 0 {
            for slot in &mut self.slots {
                slot.back_seen = 0;
            }
            self.back = 1;
        }
        let b = self.back;
        self.slots[j as usize].back_seen = b;
        self.slots[j as usize].back_dist = 0;
        self.backward.level.clear();
        self.backward.next.clear();
        self.backward.d = 0;
        self.backward.level.push(j);
        let mut best = self.close(comm, me, Dir::Backward);
        loop {
            let (a, g) = (self.forward.d, self.backward.d);
            if best <= a + g + 1 {
                return Some(best);
            }
            let (nf, nb) = (self.forward.next.len(), self.backward.next.len());
            if nf == 0 || nb == 0 {
                // one side has found all it can reach: its distances are
                // all final, and `best` is exact if it is finite
                return (best != u32::MAX).then_some(best);
            }
            let dir = if nf <= nb {
                Dir::Forward
            } else {
                Dir::Backward
            };
            let side = self.side(dir);
            std::mem::swap(&mut side.level, &mut side.next);
            side.d += 1;
            // (a node of the level just opened was checked against the
            // other side when it was found)
            best = best.min(self.close(comm, me, dir));
        }
    }

    fn side(&mut self, dir: Dir) -> &mut Side {
        match dir {
            Dir::Forward => &mut self.forward,
            Dir::Backward => &mut self.backward,
        }
    }

    /// Closes the side's level under steps into `S`, stamping what it
    /// finds (into `S`: this level; outside: the next); returns the best
    /// meeting with the other side among the nodes found.
    fn close(&mut self, comm: &CommNetwork, me: u32, dir: Dir) -> u32 {
        let b = self.back;
        let (slots, side) = match dir {
            Dir::Forward => (&mut self.slots, &mut self.forward),
            Dir::Backward => (&mut self.slots, &mut self.backward),
        };
        let d = side.d;
        let mut best = u32::MAX;
        while let Some(u) = side.level.pop() {
            for &v in comm.neighbors(u as usize) {
                let sv = &mut slots[v as usize];
                let inside = sv.in_s == me;
                let dv = if inside { d } else { d + 1 };
                let other = match dir {
                    Dir::Forward => {
                        if sv.seen == me {
                            continue;
                        }
                        sv.seen = me;
                        sv.dist = dv;
                        (sv.back_seen == b).then_some(sv.back_dist)
                    }
                    Dir::Backward => {
                        if sv.back_seen == b {
                            continue;
                        }
                        sv.back_seen = b;
                        sv.back_dist = dv;
                        (sv.seen == me).then_some(sv.dist)
                    }
                };
                if let Some(o) = other {
                    best = best.min(dv + o - u32::from(!inside));
                }
                if inside {
                    side.level.push(v);
                } else {
                    side.next.push(v);
                }
            }
        }
        best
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
