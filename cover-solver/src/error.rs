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
}
