//! Properties of the network layer, checked against independent
//! computations (petgraph's algorithms, a plain BFS written here).

use cover_graph::{
    cut_nodes, induced_connected, path_union, shortest_path, similarity, sorted_set_connected,
    BfsScratch, CommNetwork, CutScratch, EdgeList, GraphError, PhysicalNetwork,
};
use proptest::prelude::*;

/// A random edge list on `n` nodes (may hold duplicates, no self-loops).
fn edges(n: u32, max_edges: usize) -> impl Strategy<Value = Vec<(u32, u32)>> {
    proptest::collection::vec((0..n, 0..n), 0..max_edges)
        .prop_map(|v| v.into_iter().filter(|(a, b)| a != b).collect())
}

/// A connected edge list: a random spanning tree plus extra edges.
fn connected(n: u32) -> impl Strategy<Value = Vec<(u32, u32)>> {
    let tree = proptest::collection::vec(any::<u32>(), (n as usize).saturating_sub(1));
    (tree, edges(n, 3 * n as usize)).prop_map(move |(parents, extra)| {
        let mut out: Vec<(u32, u32)> = parents
            .iter()
            .enumerate()
            .map(|(k, p)| ((k + 1) as u32, p % (k as u32 + 1)))
            .collect();
        out.extend(extra);
        out
    })
}

/// A sparse connected edge list (a random spanning tree plus a few extra
/// edges), whose far pairs make `path_union` meet in the middle.
fn sparse(n: u32) -> impl Strategy<Value = Vec<(u32, u32)>> {
    let tree = proptest::collection::vec(any::<u32>(), (n as usize).saturating_sub(1));
    (tree, edges(n, n as usize / 4)).prop_map(move |(parents, extra)| {
        let mut out: Vec<(u32, u32)> = parents
            .iter()
            .enumerate()
            // a parent among the last few nodes: long, thin trees
            .map(|(k, p)| ((k + 1) as u32, k as u32 - p % (k as u32 + 1).min(4)))
            .collect();
        out.extend(extra);
        out
    })
}

/// Distances from `s` by a plain BFS over an adjacency list built here.
fn distances(n: usize, edges: &[(u32, u32)], s: usize) -> Vec<Option<usize>> {
    let mut adj = vec![Vec::new(); n];
    for &(a, b) in edges {
        adj[a as usize].push(b as usize);
        adj[b as usize].push(a as usize);
    }
    let mut d = vec![None; n];
    d[s] = Some(0);
    let mut queue = std::collections::VecDeque::from([s]);
    while let Some(u) = queue.pop_front() {
        for &v in &adj[u] {
            if d[v].is_none() {
                d[v] = Some(d[u].unwrap() + 1);
                queue.push_back(v);
            }
        }
    }
    d
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    /// Writing an edge list and reading it back gives the same edges, in
    /// order, whatever the header comments.
    #[test]
    fn edge_list_round_trips(e in edges(500, 200), header in "[ -~]{0,40}") {
        let list = EdgeList { edges: e };
        let mut buf = Vec::new();
        list.write_to(&mut buf, &[header.as_str()]).unwrap();
        let back = EdgeList::parse_bytes(&buf, "round trip").unwrap();
        prop_assert_eq!(back.edges, list.edges);
    }

    /// The communication network is accepted exactly when petgraph finds
    /// one connected component.
    #[test]
    fn connectivity_agrees_with_petgraph(n in 1u32..40, e in edges(40, 60)) {
        let e: Vec<(u32, u32)> = e.into_iter().filter(|&(a, b)| a < n && b < n).collect();
        let list = EdgeList { edges: e.clone() };
        let mut g = petgraph::graph::UnGraph::<(), ()>::new_undirected();
        let ids: Vec<_> = (0..n).map(|_| g.add_node(())).collect();
        for &(a, b) in &e {
            g.add_edge(ids[a as usize], ids[b as usize], ());
        }
        let components = petgraph::algo::connected_components(&g);
        match CommNetwork::from_edges(n as usize, &list) {
            Ok(_) => prop_assert_eq!(components, 1),
            Err(GraphError::Disconnected { components: c }) => {
                prop_assert!(components > 1);
                prop_assert_eq!(c.len(), components);
            }
            Err(other) => prop_assert!(false, "{}", other),
        }
    }

    /// `shortest_path` walks along edges, from `i` to `j`, with as many
    /// hops as a BFS distance says.
    #[test]
    fn bfs_paths_are_shortest_paths(n in 2u32..60, e in connected(60), i in 0u32..60, j in 0u32..60) {
        let e: Vec<(u32, u32)> = e.into_iter().filter(|&(a, b)| a < n && b < n).collect();
        // the spanning tree's edges below n connect 0..n
        let comm = CommNetwork::from_edges(n as usize, &EdgeList { edges: e.clone() }).unwrap();
        let (i, j) = (i % n, j % n);
        let path = shortest_path(&comm, i, j).unwrap();
        prop_assert_eq!(path[0], i);
        prop_assert_eq!(*path.last().unwrap(), j);
        for w in path.windows(2) {
            prop_assert!(comm.neighbors(w[0] as usize).contains(&w[1]));
        }
        let d = distances(n as usize, &e, i as usize);
        prop_assert_eq!(Some(path.len() - 1), d[j as usize]);
        // and a path's node set induces a connected subgraph
        let mut scratch = BfsScratch::new(n as usize);
        prop_assert!(induced_connected(&comm, &path, None, &mut scratch));
    }

    /// `path_union` (the search that meets in the middle) gives the union
    /// of the plain BFS tree's paths `Pa(s, j)` (`shortest_path`), for
    /// sources and targets far apart, with one scratch reused across
    /// searches, targets repeated and the source among them.
    #[test]
    fn path_unions_are_the_trees_paths(
        n in 2u32..200,
        dense in any::<bool>(),
        e in sparse(200),
        e2 in connected(200),
        searches in proptest::collection::vec(
            (0u32..200, proptest::collection::vec(0u32..200, 1..6)),
            1..8,
        ),
    ) {
        let e = if dense { e2 } else { e };
        let e: Vec<(u32, u32)> = e.into_iter().filter(|&(a, b)| a < n && b < n).collect();
        let comm = CommNetwork::from_edges(n as usize, &EdgeList { edges: e }).unwrap();
        let mut scratch = BfsScratch::new(n as usize);
        let mut out = Vec::new();
        for (s, targets) in searches {
            let s = s % n;
            let targets: Vec<u32> = targets.iter().map(|t| t % n).collect();
            path_union(&comm, s, &targets, &mut scratch, &mut out);
            let mut expected: Vec<u32> = targets
                .iter()
                .flat_map(|&t| shortest_path(&comm, s, t).unwrap())
                .chain([s])
                .collect();
            expected.sort_unstable();
            expected.dedup();
            prop_assert_eq!(&out, &expected, "source {} targets {:?}", s, targets);
        }
    }

    /// `S_pc` is symmetric in the two networks, within [0, 1], and 1 for a
    /// network against itself.
    #[test]
    fn similarity_is_symmetric(n in 2u32..40, e1 in connected(40), e2 in connected(40)) {
        let keep = |e: Vec<(u32, u32)>| -> EdgeList {
            EdgeList { edges: e.into_iter().filter(|&(a, b)| a < n && b < n).collect() }
        };
        let (l1, l2) = (keep(e1), keep(e2));
        let n = n as usize;
        let s12 = similarity(
            &PhysicalNetwork::from_edges(n, &l1, false).unwrap(),
            &CommNetwork::from_edges(n, &l2).unwrap(),
        );
        let s21 = similarity(
            &PhysicalNetwork::from_edges(n, &l2, false).unwrap(),
            &CommNetwork::from_edges(n, &l1).unwrap(),
        );
        prop_assert!((s12 - s21).abs() < 1e-15);
        prop_assert!((0.0..=1.0).contains(&s12));
        let s11 = similarity(
            &PhysicalNetwork::from_edges(n, &l1, false).unwrap(),
            &CommNetwork::from_edges(n, &l1).unwrap(),
        );
        prop_assert!((s11 - 1.0).abs() < 1e-15);
    }

    /// `S_pc = 2 |E_p ∩ E_c| / (|E_p| + |E_c|)` over undirected pairs,
    /// counted here from the edge lists; a directed physical network counts
    /// each edge as its pair.
    #[test]
    fn similarity_is_the_share_of_common_edges(n in 2u32..40, e1 in connected(40), e2 in connected(40), directed in any::<bool>()) {
        let keep = |e: Vec<(u32, u32)>| -> EdgeList {
            EdgeList { edges: e.into_iter().filter(|&(a, b)| a < n && b < n).collect() }
        };
        let (l1, l2) = (keep(e1), keep(e2));
        let pairs = |l: &EdgeList| -> std::collections::BTreeSet<(u32, u32)> {
            l.edges.iter().filter(|e| e.0 != e.1).map(|&(a, b)| (a.min(b), a.max(b))).collect()
        };
        let (p1, p2) = (pairs(&l1), pairs(&l2));
        let expected = if p1.is_empty() && p2.is_empty() {
            1.0
        } else {
            2.0 * p1.intersection(&p2).count() as f64 / (p1.len() + p2.len()) as f64
        };
        let n = n as usize;
        let s = similarity(
            &PhysicalNetwork::from_edges(n, &l1, directed).unwrap(),
            &CommNetwork::from_edges(n, &l2).unwrap(),
        );
        prop_assert!((s - expected).abs() < 1e-15, "{} vs {}", s, expected);
    }

    /// `induced_connected` and `sorted_set_connected` on small sets (up
    /// to eight nodes; sets of up to three are decided without a search),
    /// with and without a skipped node, against a plain search over the
    /// edges.
    #[test]
    fn small_sets_are_connected_as_a_plain_search_says(
        n in 2u32..12,
        e in edges(12, 30),
        picks in proptest::collection::vec(0u32..12, 0..9),
        skip in proptest::option::of(0u32..12),
    ) {
        let mut e: Vec<(u32, u32)> = e.into_iter().filter(|&(a, b)| a < n && b < n).collect();
        e.extend((1..n).map(|k| (k - 1, k))); // connected, as a network must be
        let comm = CommNetwork::from_edges(n as usize, &EdgeList { edges: e.clone() }).unwrap();
        let mut set: Vec<u32> = picks.iter().map(|v| v % n).collect();
        set.sort_unstable();
        set.dedup();
        set.reverse(); // any order, not only ascending
        let skip = skip.map(|v| v % n);
        let kept: Vec<u32> = set.iter().copied().filter(|&v| Some(v) != skip).collect();
        // grow from the first kept node along edges inside `kept`
        let mut reached: Vec<u32> = kept.first().copied().into_iter().collect();
        loop {
            let more: Vec<u32> = kept
                .iter()
                .copied()
                .filter(|v| !reached.contains(v))
                .filter(|&v| e.iter().any(|&(a, b)| (a == v && reached.contains(&b)) || (b == v && reached.contains(&a))))
                .collect();
            if more.is_empty() {
                break;
            }
            reached.extend(more);
        }
        let mut scratch = BfsScratch::new(n as usize);
        let connected = reached.len() == kept.len();
        prop_assert_eq!(induced_connected(&comm, &set, skip, &mut scratch), connected);
        // and the sorted set's search, with its set-sized work space
        set.reverse();
        let mut work = vec![7; 3];
        prop_assert_eq!(sorted_set_connected(&comm, &set, skip, &mut work), connected);
    }

    /// `cut_nodes` on random sets: the set is connected as the plain
    /// check says, and a node is a cut node exactly when the rest, without
    /// it, is not connected (one scratch reused across sets).
    #[test]
    fn cut_nodes_are_the_nodes_whose_removal_disconnects(
        n in 2u32..40,
        e in edges(40, 80),
        sets in proptest::collection::vec(proptest::collection::vec(0u32..40, 0..24), 1..4),
    ) {
        let mut e: Vec<(u32, u32)> = e.into_iter().filter(|&(a, b)| a < n && b < n).collect();
        e.extend((1..n).map(|k| (k - 1, k)));
        let comm = CommNetwork::from_edges(n as usize, &EdgeList { edges: e }).unwrap();
        let (mut sc, mut work) = (CutScratch::default(), Vec::new());
        for picks in sets {
            let mut set: Vec<u32> = picks.iter().map(|v| v % n).collect();
            set.sort_unstable();
            set.dedup();
            let connected = cut_nodes(&comm, &set, &mut sc);
            prop_assert_eq!(connected, sorted_set_connected(&comm, &set, None, &mut work));
            if connected {
                for (k, &v) in set.iter().enumerate() {
                    let rest = sorted_set_connected(&comm, &set, Some(v), &mut work);
                    prop_assert_eq!(sc.is_cut(k), !rest, "node {}", v);
                }
            }
        }
    }
}
