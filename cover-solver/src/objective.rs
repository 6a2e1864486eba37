//! What a cover costs.

use cover_graph::CommNetwork;

use crate::cover::intersect_count;
use crate::Cover;

/// A cover's cost as users care about it, for subsystems of dimension `n`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CoverObjective {
    /// Total observer states `n sum_p |O_p|^2 = n sum_i D(P_i)`: the
    /// network-wide compute and memory.
    Total,
    /// The worst agent's `n max_i D(P_i)`.
    Max,
    /// `w * total / N + (1 - w) * max` (both per agent, in states), `w` in
    /// `[0, 1]`.
    Mix(f64),
    /// The total, with no agent above a budget of `k` observer nodes
    /// (`D(P_i) <= k`, i.e. `n k` states): a cover over budget costs
    /// infinity. What an engineer asks for when each agent's computer has
    /// room for so many states.
    Budget(usize),
}

/// The costs of a cover.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoverCost {
    /// `n sum_i D(P_i)`.
    pub total: usize,
    /// `n max_i D(P_i)`.
    pub max: usize,
    /// Messages per observer step: for every set, the communication edges
    /// inside it, counted per set (each carries the estimates of that set).
    pub messages: usize,
    /// The state dimension `n` the costs are counted with.
    pub n: usize,
}

impl CoverCost {
    /// The costs of `cover` for state dimension `n`.
    pub fn of(cover: &Cover, comm: &CommNetwork, n: usize) -> Self {
        let total = n * cover.total();
        let max = n * cover.d_all().iter().copied().max().unwrap_or(0);
        let messages = messages_from(cover, comm, 0..cover.nodes().min(comm.nodes()));
        CoverCost {
            total,
            max,
            messages,
            n,
        }
    }

    /// The costs of `cover` counted in observer nodes (`n = 1`), without
    /// the messages (which need the network): what the strategies rank
    /// covers by.
    pub(crate) fn in_nodes(cover: &Cover) -> Self {
        CoverCost {
            total: cover.total(),
            max: cover.d_all().iter().copied().max().unwrap_or(0),
            messages: 0,
            n: 1,
        }
    }

    /// The scalar value of an objective (lower is better).
    pub fn value(&self, objective: CoverObjective, nodes: usize) -> f64 {
        objective.of(self.total as f64, self.max as f64, self.n, nodes)
    }
}

/// The messages per observer step sent from the nodes `from` to
/// higher-numbered nodes: a communication edge `u-v` carries one message
/// per set holding both ends, so `|P_u ∩ P_v|` summed over the edges is
/// the count, per set, of the edges inside it.
pub(crate) fn messages_from(
    cover: &Cover,
    comm: &CommNetwork,
    from: std::ops::Range<usize>,
) -> usize {
    let nodes = cover.nodes().min(comm.nodes());
    let mut messages = 0;
    for u in from {
        let pu = cover.memberships(u);
        for &v in comm.neighbors(u) {
            if v as usize > u && (v as usize) < nodes {
                messages += intersect_count(pu, cover.memberships(v as usize));
            }
        }
    }
    messages
}

impl CoverObjective {
    /// The objective's value for a total `total` and a worst agent `max`
    /// counted with state dimension `n`, on `nodes` nodes (lower is
    /// better); the two need not be integers (the exact search ranks
    /// lower bounds with it).
    pub(crate) fn of(self, total: f64, max: f64, n: usize, nodes: usize) -> f64 {
        match self {
            CoverObjective::Total => total,
            CoverObjective::Max => max,
            CoverObjective::Mix(w) => w * total / nodes.max(1) as f64 + (1.0 - w) * max,
            CoverObjective::Budget(k) => {
                if max <= (n * k) as f64 {
                    total
                } else {
                    f64::INFINITY
                }
            }
        }
    }
}
