//! Networks from and to [petgraph](https://docs.rs/petgraph) graphs.
//!
//! * In: [`PhysicalNetwork::from_petgraph`] and [`CommNetwork::from_petgraph`]
//!   take any petgraph graph (`Graph`, `UnGraph`, `DiGraph`, `StableGraph`,
//!   `GraphMap`, `Csr`, ...) through petgraph's visit traits; node `k` is
//!   the graph's node of index `k` ([`NodeIndexable::to_index`]: the
//!   `NodeIndex` of a `Graph`, the insertion order of a `GraphMap`).
//!   [`PhysicalNetwork::from_graphmap`] and [`CommNetwork::from_graphmap`]
//!   number a `GraphMap<u32, _, _>`'s nodes by their values instead.
//!   A directed petgraph graph gives a directed physical network (an edge
//!   `s -> t` means `s`'s state enters `t`'s dynamics, `s ∈ N_t`, as in
//!   an edge list read with `directed`); a communication network is
//!   undirected whatever the graph is. Edge weights are ignored.
//! * Out: [`PhysicalNetwork::to_digraph`] (every `j -> i` with `j ∈ N_i`),
//!   [`PhysicalNetwork::to_ungraph`] and [`CommNetwork::to_ungraph`], with
//!   node weights the ids, for petgraph's algorithms.
//!
//! The cover algorithm itself keeps its own BFS ([`crate::bfs`]): MODEL.md
//! §3 fixes the tie-break (neighbours in increasing index, first
//! discoverer is the parent), and the solver stops a search as soon as
//! every target is found and reuses one scratch for millions of searches;
//! petgraph's `Bfs` visits in its adjacency order (the reverse of
//! insertion for `Graph`) and allocates per search.
//!
//! # Example
//! ```
//! use cover_graph::{CommNetwork, PhysicalNetwork};
//! use petgraph::graph::{DiGraph, UnGraph};
//! // a ring of 4 communicating nodes, and a directed chain 0 -> 1 -> 2 -> 3
//! let ring = UnGraph::<(), ()>::from_edges([(0, 1), (1, 2), (2, 3), (3, 0)]);
//! let chain = DiGraph::<(), ()>::from_edges([(0, 1), (1, 2), (2, 3)]);
//! let comm = CommNetwork::from_petgraph(&ring).unwrap();
//! let phys = PhysicalNetwork::from_petgraph(&chain).unwrap();
//! assert_eq!(comm.neighbors(0), &[1, 3]);
//! assert_eq!(phys.neighbors(1), &[0]); // x_0 enters node 1's dynamics
//! // and back, for petgraph's algorithms
//! assert_eq!(petgraph::algo::connected_components(&comm.to_ungraph()), 1);
//! assert_eq!(phys.to_digraph().edge_count(), 3);
//! ```

use petgraph::graph::{DiGraph, UnGraph};
use petgraph::graphmap::GraphMap;
use petgraph::visit::{EdgeRef, GraphProp, IntoEdgeReferences, NodeCount, NodeIndexable};
use petgraph::EdgeType;

use crate::{CommNetwork, EdgeList, GraphError, PhysicalNetwork};

/// The edges of `g` as node indices, and its node count (the index bound,
/// so that a graph with removed nodes keeps its numbering).
fn petgraph_edges<G>(g: G) -> Result<(usize, EdgeList), GraphError>
where
    G: IntoEdgeReferences + NodeIndexable + NodeCount,
{
    let nodes = g.node_bound();
    if nodes > u32::MAX as usize {
        return Err(GraphError::TooManyNodes { nodes });
    }
    let edges = g
        .edge_references()
        .map(|e| (g.to_index(e.source()) as u32, g.to_index(e.target()) as u32))
        .collect();
    Ok((nodes, EdgeList { edges }))
}

/// The edges of a `GraphMap<u32, _, _>` by node value, and the node count
/// (the largest value + 1).
fn graphmap_edges<E, Ty: EdgeType>(g: &GraphMap<u32, E, Ty>) -> (usize, EdgeList) {
    let nodes = g.nodes().map(|v| v as usize + 1).max().unwrap_or(0);
    let edges = g.all_edges().map(|(s, t, _)| (s, t)).collect();
    (nodes, EdgeList { edges })
}

impl PhysicalNetwork {
    /// The physical network of a petgraph graph: directed if the graph is
    /// (`s -> t` means `s ∈ N_t`), node `k` the graph's node of index `k`
    /// (see the [module](crate::interop) documentation).
    ///
    /// # Errors
    /// As [`PhysicalNetwork::from_edges`]; more than `u32::MAX` nodes.
    pub fn from_petgraph<G>(g: G) -> Result<Self, GraphError>
    where
        G: IntoEdgeReferences + NodeIndexable + NodeCount + GraphProp,
    {
        let directed = g.is_directed();
        let (nodes, list) = petgraph_edges(g)?;
        PhysicalNetwork::from_edges(nodes, &list, directed)
    }

    /// The physical network of a `GraphMap` keyed by node id (`nodes` =
    /// the largest id + 1).
    ///
    /// # Errors
    /// As [`PhysicalNetwork::from_edges`].
    pub fn from_graphmap<E, Ty: EdgeType>(g: &GraphMap<u32, E, Ty>) -> Result<Self, GraphError> {
        let (nodes, list) = graphmap_edges(g);
        PhysicalNetwork::from_edges(nodes, &list, Ty::is_directed())
    }

    /// The network as a directed petgraph graph: an edge `j -> i` for every
    /// `j ∈ N_i` (both directions for an undirected network); node weights
    /// are the ids.
    pub fn to_digraph(&self) -> DiGraph<u32, ()> {
        let mut g = DiGraph::with_capacity(self.nodes(), self.adjacency().entries());
        for i in 0..self.nodes() {
            g.add_node(i as u32);
        }
        for i in 0..self.nodes() {
            for &j in self.neighbors(i) {
                g.add_edge(j.into(), (i as u32).into(), ());
            }
        }
        g
    }

    /// The network's undirected edges as a petgraph graph (node weights
    /// are the ids).
    pub fn to_ungraph(&self) -> UnGraph<u32, ()> {
        ungraph(self.nodes(), self.undirected_edges())
    }
}

impl CommNetwork {
    /// The communication network of a petgraph graph (its edges taken as
    /// undirected), node `k` the graph's node of index `k`.
    ///
    /// # Errors
    /// As [`CommNetwork::from_edges`] (self-loops, a disconnected graph);
    /// more than `u32::MAX` nodes.
    pub fn from_petgraph<G>(g: G) -> Result<Self, GraphError>
    where
        G: IntoEdgeReferences + NodeIndexable + NodeCount,
    {
        let (nodes, list) = petgraph_edges(g)?;
        CommNetwork::from_edges(nodes, &list)
    }

    /// The communication network of a `GraphMap` keyed by node id.
    ///
    /// # Errors
    /// As [`CommNetwork::from_edges`].
    pub fn from_graphmap<E, Ty: EdgeType>(g: &GraphMap<u32, E, Ty>) -> Result<Self, GraphError> {
        let (nodes, list) = graphmap_edges(g);
        CommNetwork::from_edges(nodes, &list)
    }

    /// The network as a petgraph graph (node weights are the ids).
    pub fn to_ungraph(&self) -> UnGraph<u32, ()> {
        ungraph(self.nodes(), self.edges())
    }
}

fn ungraph(nodes: usize, edges: Vec<(u32, u32)>) -> UnGraph<u32, ()> {
    let mut g = UnGraph::with_capacity(nodes, edges.len());
    for i in 0..nodes {
        g.add_node(i as u32);
    }
    for (u, v) in edges {
        g.add_edge(u.into(), v.into(), ());
    }
    g
}
