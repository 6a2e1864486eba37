//! Lower bounds on the observer dimension of every valid cover.

use std::collections::VecDeque;

use crate::CoverProblem;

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
    let (phys, comm) = (problem.physical(), problem.communication());
    let n = problem.nodes();
    // undirected requirement: j ∈ N_i or i ∈ N_j both need a set with i, j;
    // the bound for i uses its own N_i only (D(P_i) must cover N_i)
    let mut in_s = vec![u32::MAX; n];
    let mut dist = vec![u32::MAX; n];
    let mut stamp = vec![u32::MAX; n];
    let mut basic = Vec::with_capacity(n);
    let mut improved = Vec::with_capacity(n);
    let mut dq: VecDeque<u32> = VecDeque::new();
    for i in 0..n {
        let nb = phys.neighbors(i);
        basic.push(nb.len() + 1);
        in_s[i] = i as u32;
        for &j in nb {
            in_s[j as usize] = i as u32;
        }
        let mut remaining = nb.len();
        let mut extra = 0u32;
        if remaining > 0 {
            dq.clear();
            dq.push_back(i as u32);
            stamp[i] = i as u32;
            dist[i] = 0;
            let mut settled = vec![];
            while let Some(u) = dq.pop_front() {
                let du = dist[u as usize];
                if in_s[u as usize] == i as u32 && u as usize != i && !settled.contains(&u) {
                    settled.push(u);
                    extra = extra.max(du);
                    remaining -= 1;
                    if remaining == 0 {
                        break;
                    }
                }
                for &v in comm.neighbors(u as usize) {
                    let w = u32::from(in_s[v as usize] != i as u32);
                    let nd = du + w;
                    if stamp[v as usize] != i as u32 || nd < dist[v as usize] {
                        stamp[v as usize] = i as u32;
                        dist[v as usize] = nd;
                        if w == 0 {
                            dq.push_front(v);
                        } else {
                            dq.push_back(v);
                        }
                    }
                }
            }
        }
        improved.push(nb.len() + 1 + extra as usize);
    }
    LowerBounds {
        basic_sum: basic.iter().sum(),
        improved_sum: improved.iter().sum(),
        basic_max: basic.iter().copied().max().unwrap_or(0),
        improved_max: improved.iter().copied().max().unwrap_or(0),
        basic,
        improved,
    }
}
