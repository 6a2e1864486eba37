//! Covers for the cover-based distributed observer.
//!
//! A **cover** is a list of node sets `O_0, O_1, ...`; `P_i` are the sets
//! containing node `i`, `O(P_i)` their union and `D(P_i) = sum_{O ∈ P_i} |O|`.
//! Agent `i` runs a local observer of dimension `n * D(P_i)`. A cover is
//! **valid** (MODEL.md §2) when every node is in a set, every set induces a
//! connected subgraph of the communication network, and
//! `N_i ∪ {i} ⊆ O(P_i)` for every node.
//!
//! This crate provides
//! * [`Cover`], the data type;
//! * [`CoverStrategy`], the seam for algorithms, and [`PaperGreedy`], the
//!   paper's coverage algorithm exactly as MODEL.md §3 pins it down (phase 1
//!   with BFS paths, singleton fill-in, phase 2 merging with the `|M_i|`
//!   limit); `PaperGreedySettings { phase1_only: true, .. }` stops before
//!   merging;
//! * [`PairMerge`], a better strategy (about 20–25 % fewer observer states
//!   on the grids) for the objectives of [`CoverObjective`], [`Exact`], the
//!   optimum on small networks, and [`MultiStart`], any strategy from
//!   several starts on random relabellings of the nodes (seeded), the best
//!   cover kept;
//! * [`validate`] (every violation, structured), [`pareto_check`] (every
//!   improving move of kinds (a) delete a node from a set and (b) delete a
//!   set contained in another) and [`prune`] (apply them until none is left);
//! * [`CoverStats`]: per-agent dimensions against the traditional observer
//!   and the lower bound `|N_i ∪ {i}|`.
//!
//! # Example
//! ```
//! use cover_graph::{CommNetwork, EdgeList, PhysicalNetwork};
//! use cover_solver::{pareto_check, validate, CoverProblem, CoverStats, CoverStrategy, PaperGreedy};
//! // a star: centre 0, leaves 1..=8 (the paper's second example)
//! let e = EdgeList { edges: (1..9).map(|k| (0, k)).collect() };
//! let p = PhysicalNetwork::from_edges(9, &e, false).unwrap();
//! let c = CommNetwork::from_edges(9, &e).unwrap();
//! let problem = CoverProblem::new(&p, &c).unwrap();
//! let sol = PaperGreedy::default().solve(&problem).unwrap();
//! assert_eq!(sol.cover.sets().len(), 8);
//! assert!(validate(&problem, &sol.cover).is_empty());
//! assert!(pareto_check(&problem, &sol.cover).is_empty());
//! let stats = CoverStats::new(&problem, &sol.cover, 2);
//! assert_eq!(stats.max_dim, 2 * 16); // the centre is in 8 sets of 2
//! ```

mod bounds;
mod check;
mod cover;
mod error;
mod exact;
pub mod job;
mod multistart;
mod objective;
mod pairs;
mod paper;
mod stats;
mod strategy;

// the network types this crate's API takes, so that a user needs no second
// dependency to call it
pub use cover_graph;
pub use cover_graph::{node_count, similarity, CommNetwork, EdgeList, GraphError, PhysicalNetwork};

pub use bounds::{lower_bounds, LowerBounds};
pub use check::{pareto_check, prune, validate, ParetoMove, PruneReport, Violation};
pub use cover::Cover;
pub use error::CoverError;
pub use exact::{Exact, ExactSettings, ExactSolution};
pub use job::{CoverJob, CoverReport, StrategyKind};
pub use multistart::{MultiStart, MultiStartSettings};
pub use objective::{CoverCost, CoverObjective};
pub use pairs::{PairMerge, PairMergeSettings};
pub use paper::{MergeRecord, PaperGreedy, PaperGreedySettings};
pub use stats::CoverStats;
pub use strategy::{CoverProblem, CoverSolution, CoverStrategy, SolveInfo};

#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
