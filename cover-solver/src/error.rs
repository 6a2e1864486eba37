//! The error type of this crate.

/// Bad input to the cover solver.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CoverError {
    /// The two networks have different node counts.
    #[error("the physical network has {physical} nodes but the communication network has {communication}")]
    SizeMismatch {
        /// Nodes of the physical network.
        physical: usize,
        /// Nodes of the communication network.
        communication: usize,
    },
    /// A cover set names a node that does not exist.
    #[error("cover set {set} contains node {node}, but there are only {nodes} nodes")]
    NodeOutOfRange {
        /// The set's index.
        set: usize,
        /// The node id.
        node: usize,
        /// The node count.
        nodes: usize,
    },
    /// The exact solver handles at most 64 nodes and 128 requirements.
    #[error("the exact solver handles at most 64 nodes and 128 requirements (pairs plus nodes without one); this problem has {nodes} nodes and {requirements} requirements")]
    TooLarge {
        /// Nodes.
        nodes: usize,
        /// Requirement pairs plus nodes without a pair.
        requirements: usize,
    },
    /// The strategy does not offer what was asked.
    #[error("{0}")]
    Unsupported(String),
    /// A network could not be built (from [`cover_graph::GraphError`]).
    #[error(transparent)]
    Graph(#[from] cover_graph::GraphError),
}
