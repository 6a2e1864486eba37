//! Networks of the cover-based distributed observer.
//!
//! A large-scale system of `N` subsystems has two networks over the nodes
//! `0..N` (MODEL.md §1):
//!
//! * the **physical network** ([`PhysicalNetwork`]): `N_i = { j ≠ i : A_ij ≠ 0 }`,
//!   the nodes whose state enters node `i`'s dynamics; possibly directed;
//! * the **communication network** ([`CommNetwork`]): undirected, simple and
//!   connected; `C_i` are the nodes `i` can talk to.
//!
//! Their **similarity** is `S_pc = 2 |E_c ∩ E_p| / (|E_c| + |E_p|)` over
//! undirected edge sets ([`similarity`]).
//!
//! The cover algorithm needs BFS shortest-path trees with a fixed tie-break
//! ([`path_union`], [`shortest_path`]) and connectivity of induced subgraphs
//! ([`induced_connected`]); both run in time proportional to what they
//! visit, with a reusable [`BfsScratch`].
//!
//! Networks convert from and to petgraph graphs ([`interop`]).
//!
//! Edge lists are read and written by [`EdgeList`] (format in
//! [`edgelist`]); seeded generators of grid-like networks at a chosen
//! similarity are in [`generate`].
//!
//! # Example
//! ```
//! use cover_graph::{similarity, CommNetwork, EdgeList, PhysicalNetwork};
//! let phys = EdgeList::parse("0,1\n1,2\n2,3\n", "phys").unwrap();
//! let comm = EdgeList::parse("0,1\n1,2\n1,3\n", "comm").unwrap();
//! let n = cover_graph::node_count(&[&phys, &comm], None).unwrap();
//! let p = PhysicalNetwork::from_edges(n, &phys, false).unwrap();
//! let c = CommNetwork::from_edges(n, &comm).unwrap();
//! assert_eq!(n, 4);
//! assert!((similarity(&p, &c) - 2.0 / 3.0).abs() < 1e-12);
//! ```

pub mod bfs;
pub mod edgelist;
mod error;
pub mod generate;
pub mod interop;
pub mod layout;
mod network;

pub use bfs::{
    bfs_tree, cut_nodes, induced_connected, path_union, shortest_path, sorted_set_connected,
    BfsScratch, CutScratch,
};
pub use edgelist::EdgeList;
pub use error::{ComponentInfo, GraphError};
pub use generate::{random_grid, rewire_communication, GRID_WINDOW};
pub use network::{
    network_pair, node_count, similarity, Adjacency, CommNetwork, NamedList, NetworkPair,
    PhysicalNetwork,
};

#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
