//! The error type of this crate.

use std::path::PathBuf;

/// One connected component of a graph, as reported in a
/// [`GraphError::Disconnected`] error.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ComponentInfo {
    /// Number of nodes in the component.
    pub size: usize,
    /// The lowest node id of the component.
    pub representative: u32,
}

/// Everything that can go wrong when reading or building a network.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GraphError {
    /// A line of an edge list could not be parsed.
    #[error("{origin}:{line}: {message}")]
    Parse {
        /// The file (or other origin) the text came from.
        origin: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong with the line.
        message: String,
    },
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The communication network has self-loops (`i -- i`).
    #[error("the communication network has self-loops at node(s) {}", list(nodes))]
    SelfLoop {
        /// The nodes with a self-loop, ascending.
        nodes: Vec<u32>,
    },
    /// The communication network is not connected (Assumption 2).
    #[error("the communication network is not connected: it has {} components ({})",
        components.len(), describe_components(components))]
    Disconnected {
        /// The components, largest first (ties by lowest node id).
        components: Vec<ComponentInfo>,
    },
    /// The communication network has more nodes than its edges can connect
    /// (for more than a million nodes, checked before anything of the size
    /// of the node count is made, so that a stray large id is an error, not
    /// an allocation of billions of nodes).
    #[error("the communication network has {nodes} nodes but only {edges} edge(s): a connected network on n nodes needs at least n - 1 (without --nodes the node count is the largest id + 1: are the ids 0-based and contiguous?)")]
    TooFewEdges {
        /// The node count.
        nodes: usize,
        /// The edges listed (repeats counted).
        edges: usize,
    },
    /// A node id is not below the node count.
    #[error("node id {id} is out of range: the network has {nodes} nodes (ids 0..{nodes})")]
    NodeOutOfRange {
        /// The offending id.
        id: u64,
        /// The node count.
        nodes: usize,
    },
    /// A graph with more nodes than 32-bit ids can number.
    #[error("the graph has {nodes} nodes: node ids are 32-bit, at most 4294967295 nodes")]
    TooManyNodes {
        /// The graph's node count.
        nodes: usize,
    },
    /// An error in one edge list of a pair (see [`crate::network_pair`]),
    /// named by the list's origin (its file).
    #[error("{origin}: {message}")]
    InList {
        /// The file (or other origin) of the list.
        origin: String,
        /// What is wrong.
        message: String,
    },
    /// The requested node count is smaller than the ids in the edge lists need.
    #[error("--nodes {requested} is too small: the edge lists use node id {max_id}")]
    TooFewNodes {
        /// The node count asked for.
        requested: usize,
        /// The largest id found.
        max_id: u32,
    },
}

fn list(nodes: &[u32]) -> String {
    const SHOW: usize = 10;
    let mut s: Vec<String> = nodes.iter().take(SHOW).map(|v| v.to_string()).collect();
    if nodes.len() > SHOW {
        s.push(format!("... ({} in all)", nodes.len()));
    }
    s.join(", ")
}

fn describe_components(c: &[ComponentInfo]) -> String {
    const SHOW: usize = 8;
    let mut s: Vec<String> = c
        .iter()
        .take(SHOW)
        .map(|c| format!("{} node(s) including node {}", c.size, c.representative))
        .collect();
    if c.len() > SHOW {
        s.push(format!("... and {} more", c.len() - SHOW));
    }
    s.join("; ")
}
