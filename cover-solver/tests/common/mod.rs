//! Helpers shared by the integration tests.
#![allow(dead_code)]

use cover_graph::{node_count, CommNetwork, EdgeList, PhysicalNetwork};

/// The repo's data folder.
pub fn data_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/grids")
}

/// Loads a shipped grid: physical and communication network.
pub fn load_grid(name: &str) -> (PhysicalNetwork, CommNetwork) {
    let d = data_dir();
    let p = EdgeList::read(d.join(format!("{name}.csv"))).unwrap();
    let c = EdgeList::read(d.join(format!("{name}.comm.csv"))).unwrap();
    let n = node_count(&[&p, &c], None).unwrap();
    (
        PhysicalNetwork::from_edges(n, &p, false).unwrap(),
        CommNetwork::from_edges(n, &c).unwrap(),
    )
}

/// Networks from 1-based edge lists (as the paper writes them).
pub fn one_based(
    nodes: usize,
    phys: &[(u32, u32)],
    comm: &[(u32, u32)],
    directed: bool,
) -> (PhysicalNetwork, CommNetwork) {
    let z = |e: &[(u32, u32)]| EdgeList {
        edges: e.iter().map(|&(a, b)| (a - 1, b - 1)).collect(),
    };
    (
        PhysicalNetwork::from_edges(nodes, &z(phys), directed).unwrap(),
        CommNetwork::from_edges(nodes, &z(comm)).unwrap(),
    )
}

pub const GRIDS: [&str; 7] = [
    "case14",
    "case30",
    "case39",
    "case57",
    "case118",
    "case300",
    "case1354pegase",
];
