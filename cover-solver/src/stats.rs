//! Cover statistics against the traditional observer and the lower bound.

use serde::Serialize;

use crate::{Cover, CoverProblem};

/// Statistics of a cover for subsystems of state dimension `n`.
///
/// The local observer on agent `i` has dimension `n * D(P_i)`; the
/// traditional distributed observer has `n * N` on every agent; the
/// per-agent lower bound is `n * |N_i ∪ {i}|` (every valid cover has
/// `O(P_i) ⊇ N_i ∪ {i}`, so `D(P_i) >= |N_i ∪ {i}|`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CoverStats {
    /// State dimension per subsystem.
    pub n: usize,
    /// `n * max_i D(P_i)`.
    pub max_dim: usize,
    /// `n * min_i D(P_i)`.
    pub min_dim: usize,
    /// `n * mean_i D(P_i)`.
    pub mean_dim: f64,
    /// `sum_i D(P_i) = sum_p |O_p|^2` (in units of `n`).
    pub sum_d: usize,
    /// `n * N`, the traditional observer's dimension on every agent.
    pub traditional_dim: usize,
    /// `100 (max_dim - traditional) / traditional` (negative = smaller).
    pub max_reduction_pct: f64,
    /// `100 (mean_dim - traditional) / traditional`.
    pub mean_reduction_pct: f64,
    /// Number of cover sets.
    pub sets_count: usize,
    /// Largest set.
    pub max_set_size: usize,
    /// Mean set size.
    pub mean_set_size: f64,
    /// `|N_i ∪ {i}|` per node.
    pub lower_bound: Vec<usize>,
    /// `sum_i |N_i ∪ {i}|`.
    pub lower_bound_sum: usize,
    /// `n * max_i |N_i ∪ {i}|`.
    pub lower_bound_max_dim: usize,
    /// `n * mean_i |N_i ∪ {i}|`.
    pub lower_bound_mean_dim: f64,
    /// Nodes with `D(P_i) = |N_i ∪ {i}|`.
    pub nodes_at_lower_bound: usize,
    /// `100 (sum_d - lower_bound_sum) / lower_bound_sum`: how far the total
    /// is above the sum of the per-agent bounds.
    pub lower_bound_gap_pct: f64,
    /// Total observer states `n * sum_d`.
    pub total_states: usize,
}

impl CoverStats {
    /// Statistics of `cover` on `problem` for state dimension `n`.
    ///
    /// # Example
    /// ```
    /// use cover_graph::{CommNetwork, EdgeList, PhysicalNetwork};
    /// use cover_solver::{Cover, CoverProblem, CoverStats};
    /// let e = EdgeList { edges: vec![(0, 1), (1, 2)] };
    /// let (p, c) = (PhysicalNetwork::from_edges(3, &e, false).unwrap(), CommNetwork::from_edges(3, &e).unwrap());
    /// let cover = Cover::from_sets(3, vec![vec![0, 1], vec![1, 2]]).unwrap();
    /// let s = CoverStats::new(&CoverProblem::new(&p, &c).unwrap(), &cover, 2);
    /// assert_eq!((s.max_dim, s.min_dim, s.traditional_dim), (8, 4, 6));
    /// assert_eq!(s.lower_bound, vec![2, 3, 2]);
    /// ```
    pub fn new(problem: &CoverProblem<'_>, cover: &Cover, n: usize) -> Self {
        let nodes = problem.nodes();
        let d = cover.d_all();
        let lb: Vec<usize> = (0..nodes)
            .map(|i| problem.physical().neighbors(i).len() + 1)
            .collect();
        let sum_d: usize = d.iter().sum();
        let lb_sum: usize = lb.iter().sum();
        let nf = nodes.max(1) as f64;
        let trad = n * nodes;
        let pct = |x: f64| {
            if trad == 0 {
                0.0
            } else {
                100.0 * (x - trad as f64) / trad as f64
            }
        };
        let max_dim = n * d.iter().copied().max().unwrap_or(0);
        let mean_dim = n as f64 * sum_d as f64 / nf;
        let sets = cover.sets();
        let set_total: usize = sets.iter().map(Vec::len).sum();
        CoverStats {
            n,
            max_dim,
            min_dim: n * d.iter().copied().min().unwrap_or(0),
            mean_dim,
            sum_d,
            traditional_dim: trad,
            max_reduction_pct: pct(max_dim as f64),
            mean_reduction_pct: pct(mean_dim),
            sets_count: sets.len(),
            max_set_size: sets.iter().map(Vec::len).max().unwrap_or(0),
            mean_set_size: set_total as f64 / sets.len().max(1) as f64,
            lower_bound_sum: lb_sum,
            lower_bound_max_dim: n * lb.iter().copied().max().unwrap_or(0),
            lower_bound_mean_dim: n as f64 * lb_sum as f64 / nf,
            nodes_at_lower_bound: (0..nodes).filter(|&i| d[i] == lb[i]).count(),
            lower_bound_gap_pct: if lb_sum == 0 {
                0.0
            } else {
                100.0 * (sum_d as f64 - lb_sum as f64) / lb_sum as f64
            },
            total_states: n * sum_d,
            lower_bound: lb,
        }
    }
}
