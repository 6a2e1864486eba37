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
    /// where the strategy has such a phase.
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
