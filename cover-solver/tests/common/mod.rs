//! Helpers shared by the integration tests.
#![allow(dead_code)]

use cover_graph::{node_count, CommNetwork, EdgeList, PhysicalNetwork};
use proptest::prelude::*;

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

/// A random connected communication network (random tree plus extra edges)
/// and a random physical network, directed or not, on 2 ..= `max` nodes:
/// `(nodes, communication edges, physical edges, directed)`.
pub fn networks(max: usize) -> impl Strategy<Value = (usize, EdgeList, EdgeList, bool)> {
    (2usize..=max).prop_flat_map(|n| {
        let tree = proptest::collection::vec(any::<prop::sample::Index>(), n - 1);
        let extra = proptest::collection::vec((0..n as u32, 0..n as u32), 0..n);
        let phys = proptest::collection::vec((0..n as u32, 0..n as u32), 0..2 * n);
        (Just(n), tree, extra, phys, any::<bool>()).prop_map(|(n, tree, extra, phys, directed)| {
            let mut comm: Vec<(u32, u32)> = tree
                .iter()
                .enumerate()
                .map(|(k, ix)| (ix.index(k + 1) as u32, k as u32 + 1))
                .collect();
            comm.extend(extra.into_iter().filter(|e| e.0 != e.1));
            (
                n,
                EdgeList { edges: comm },
                EdgeList { edges: phys },
                directed,
            )
        })
    })
}
