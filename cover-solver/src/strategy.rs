//! The problem, the strategy trait and what a strategy returns.

use cover_graph::{CommNetwork, PhysicalNetwork};

use crate::{Cover, CoverError, MergeRecord};

/// A cover problem: a physical and a communication network over the same
/// nodes. Checked when built.
#[derive(Debug, Clone, Copy)]
pub struct CoverProblem<'a> {
    phys: &'a PhysicalNetwork,
    comm: &'a CommNetwork,
}

impl<'a> CoverProblem<'a> {
    /// The problem for these networks.
    ///
    /// # Errors
    /// [`CoverError::SizeMismatch`] if the node counts differ.
    pub fn new(phys: &'a PhysicalNetwork, comm: &'a CommNetwork) -> Result<Self, CoverError> {
        if phys.nodes() != comm.nodes() {
            return Err(CoverError::SizeMismatch {
                physical: phys.nodes(),
                communication: comm.nodes(),
            });
        }
        Ok(CoverProblem { phys, comm })
    }

    /// The physical network.
    pub fn physical(&self) -> &'a PhysicalNetwork {
        self.phys
    }

    /// The communication network.
    pub fn communication(&self) -> &'a CommNetwork {
        self.comm
    }

    /// Number of nodes.
    pub fn nodes(&self) -> usize {
        self.phys.nodes()
    }

    /// The requirement pairs `{i, j}`, `i < j`, sorted: `j ∈ N_i` or
    /// `i ∈ N_j`. Validity (MODEL.md §2) asks for each a set holding both.
    pub fn requirement_pairs(&self) -> Vec<(u32, u32)> {
        if !self.phys.is_directed() {
            // the rows are symmetric, sorted and distinct: each pair once,
            // in order, from its lower end
            let mut pairs = Vec::with_capacity(self.phys.adjacency().entries() / 2);
            for i in 0..self.nodes() {
                let row = self.phys.neighbors(i);
                let above = row.partition_point(|&j| j as usize <= i);
                pairs.extend(row[above..].iter().map(|&j| (i as u32, j)));
            }
            return pairs;
        }
        let mut pairs: Vec<(u32, u32)> = (0..self.nodes())
            .flat_map(|i| {
                self.phys
                    .neighbors(i)
                    .iter()
                    .map(move |&j| ((i as u32).min(j), (i as u32).max(j)))
            })
            .filter(|&(a, b)| a != b)
            .collect();
        pairs.sort_unstable();
        pairs.dedup();
        pairs
    }
}

/// Diagnostics of a solve.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SolveInfo {
    /// The strategy's name.
    pub strategy: String,
    /// The cover after phase 1 (and the singletons), ids = creation order,
    /// where the strategy has such a phase (and, for [`crate::PaperGreedy`],
    /// keeps it: `record_phase1`).
    pub phase1_sets: Option<Vec<Vec<u32>>>,
    /// Singleton sets added for nodes no set contained.
    pub singletons_added: usize,
    /// Every merge applied, in order.
    pub merges: Vec<MergeRecord>,
    /// Nodes (in processing order) whose merge-candidate enumeration was cut
    /// at the limit.
    pub merge_limit_hit: Vec<u32>,
    /// The merge limit in force.
    pub merge_limit: usize,
    /// For a strategy that proves optimality ([`crate::Exact`]): whether it
    /// did (`Some(false)`: a limit stopped the search, and the cover is
    /// the best one found); `None` for the heuristics.
    pub proven_optimal: Option<bool>,
}

impl SolveInfo {
    /// Empty diagnostics for a strategy.
    pub fn new(strategy: &str) -> Self {
        SolveInfo {
            strategy: strategy.to_string(),
            ..Default::default()
        }
    }
}

/// What a strategy returns: the cover (no empty sets) and its diagnostics.
#[derive(Debug, Clone)]
pub struct CoverSolution {
    /// The cover.
    pub cover: Cover,
    /// Diagnostics.
    pub info: SolveInfo,
}

/// A way of computing a cover. Implementations must always return a valid
/// cover (MODEL.md §2) for a valid problem and be deterministic.
pub trait CoverStrategy {
    /// A short name (used by `cbdo cover --strategy`).
    fn name(&self) -> &str;

    /// Computes a cover.
    ///
    /// # Errors
    /// A [`CoverError`] when the problem cannot be solved.
    fn solve(&self, problem: &CoverProblem<'_>) -> Result<CoverSolution, CoverError>;
}

#[cfg(test)]
mod tests {
    use super::CoverProblem;
    use cover_graph::{random_grid, rewire_communication, CommNetwork, EdgeList, PhysicalNetwork};

    /// The pairs straight from the symmetric rows equal the pairs of the
    /// same edges read as directed both ways (sorted and de-duplicated).
    #[test]
    fn undirected_pairs_match_the_general_construction() {
        for seed in 0..8u64 {
            let n = 40 + 10 * seed as usize;
            let pl = random_grid(n, 3.0, seed);
            let cl = rewire_communication(n, &pl, 0.7, 50 + seed);
            let c = CommNetwork::from_edges(n, &cl).unwrap();
            let undirected = PhysicalNetwork::from_edges(n, &pl, false).unwrap();
            let both_ways = EdgeList {
                edges: pl
                    .edges
                    .iter()
                    .flat_map(|&(s, t)| [(s, t), (t, s)])
                    .collect(),
            };
            let directed = PhysicalNetwork::from_edges(n, &both_ways, true).unwrap();
            let a = CoverProblem::new(&undirected, &c)
                .unwrap()
                .requirement_pairs();
            let b = CoverProblem::new(&directed, &c)
                .unwrap()
                .requirement_pairs();
            assert!(!a.is_empty());
            assert_eq!(a, b, "seed {seed}");
        }
    }
}
