//! Networks from and to petgraph graphs, both ways, and the crate's
//! connectivity checks against petgraph's algorithms.

use cover_graph::{random_grid, CommNetwork, EdgeList, GraphError, PhysicalNetwork};
use petgraph::graph::{DiGraph, UnGraph};
use petgraph::graphmap::{DiGraphMap, UnGraphMap};
use proptest::prelude::*;

fn ring_list(n: u32) -> EdgeList {
    EdgeList {
        edges: (0..n).map(|k| (k, (k + 1) % n)).collect(),
    }
}

#[test]
fn a_network_survives_the_round_trip_through_petgraph() {
    let list = random_grid(60, 3.0, 7);
    let phys = PhysicalNetwork::from_edges(60, &list, false).unwrap();
    let comm = CommNetwork::from_edges(60, &list).unwrap();
    let back = CommNetwork::from_petgraph(&comm.to_ungraph()).unwrap();
    assert_eq!(back.edges(), comm.edges());
    let p = PhysicalNetwork::from_petgraph(&phys.to_ungraph()).unwrap();
    assert_eq!(p.undirected_edges(), phys.undirected_edges());
    for i in 0..phys.nodes() {
        assert_eq!(p.neighbors(i), phys.neighbors(i), "node {i}");
    }
    // the directed view keeps every j -> i of an undirected network twice
    assert_eq!(phys.to_digraph().edge_count(), 2 * phys.edge_count());
}

#[test]
fn a_directed_graph_gives_a_directed_physical_network() {
    let g = DiGraph::<(), f64>::from_edges([(0, 1, 0.5), (2, 1, 1.0), (1, 3, 2.0)]);
    let p = PhysicalNetwork::from_petgraph(&g).unwrap();
    assert!(p.is_directed());
    assert_eq!(p.neighbors(1), &[0, 2]);
    assert_eq!(p.neighbors(3), &[1]);
    assert!(p.neighbors(0).is_empty());
    let d = p.to_digraph();
    let mut e: Vec<(usize, usize)> = d
        .edge_indices()
        .map(|k| {
            let (s, t) = d.edge_endpoints(k).unwrap();
            (s.index(), t.index())
        })
        .collect();
    e.sort_unstable();
    assert_eq!(e, vec![(0, 1), (1, 3), (2, 1)]);
}

#[test]
fn graphmaps_are_numbered_by_node_value() {
    // inserted out of order: the ids are the values, not the insertion order
    let mut g = UnGraphMap::<u32, ()>::new();
    g.add_edge(5, 3, ());
    g.add_edge(3, 0, ());
    g.add_edge(0, 1, ());
    g.add_edge(1, 2, ());
    g.add_edge(2, 4, ());
    let c = CommNetwork::from_graphmap(&g).unwrap();
    assert_eq!(c.nodes(), 6);
    assert_eq!(c.neighbors(3), &[0, 5]);
    let mut d = DiGraphMap::<u32, ()>::new();
    d.add_edge(4, 0, ());
    let p = PhysicalNetwork::from_graphmap(&d).unwrap();
    assert_eq!((p.nodes(), p.neighbors(0)), (5, &[4u32][..]));
}

#[test]
fn a_disconnected_or_looped_petgraph_is_refused_as_from_an_edge_list() {
    let two = UnGraph::<(), ()>::from_edges([(0, 1), (2, 3)]);
    assert!(matches!(
        CommNetwork::from_petgraph(&two),
        Err(GraphError::Disconnected { .. })
    ));
    let looped = UnGraph::<(), ()>::from_edges([(0, 1), (1, 1)]);
    assert!(matches!(
        CommNetwork::from_petgraph(&looped),
        Err(GraphError::SelfLoop { .. })
    ));
}

proptest! {
    /// The crate's component count (through its connectivity error) agrees
    /// with petgraph's `connected_components` on random edge sets.
    #[test]
    fn connectivity_agrees_with_petgraph(
        n in 2u32..30,
        edges in proptest::collection::vec((0u32..30, 0u32..30), 0..60),
    ) {
        let edges: Vec<(u32, u32)> = edges
            .into_iter()
            .filter(|&(u, v)| u < n && v < n && u != v)
            .collect();
        let g = UnGraph::<(), ()>::from_edges(edges.iter().copied());
        let mut g = g;
        while (g.node_count() as u32) < n {
            g.add_node(());
        }
        let expected = petgraph::algo::connected_components(&g);
        match CommNetwork::from_edges(n as usize, &EdgeList { edges }) {
            Ok(c) => {
                prop_assert_eq!(expected, 1);
                prop_assert_eq!(petgraph::algo::connected_components(&c.to_ungraph()), 1);
            }
            Err(GraphError::Disconnected { components }) => {
                prop_assert_eq!(components.len(), expected)
            }
            Err(GraphError::TooFewEdges { .. }) => prop_assert!(expected > 1),
            Err(e) => prop_assert!(false, "unexpected error {e}"),
        }
    }
}

#[test]
fn a_ring_through_petgraph_has_the_ring_s_neighbours() {
    let c = CommNetwork::from_edges(5, &ring_list(5)).unwrap();
    let g = c.to_ungraph();
    assert_eq!(g.node_count(), 5);
    assert_eq!(g.edge_count(), 5);
    assert_eq!(
        CommNetwork::from_petgraph(&g).unwrap().neighbors(0),
        &[1, 4]
    );
}
