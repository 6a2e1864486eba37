//! Seeded generators of physical and communication networks.
//!
//! [`random_grid`] makes a connected, sparse, grid-like physical network
//! (a random tree with local attachments plus local cross edges, so that
//! distances grow with the network like in a transmission grid);
//! [`rewire_communication`] derives a communication network at a target
//! similarity the way the shared grid datasets were made: a seeded share of
//! the physical edges is each replaced by an edge from one of its ends to a
//! node at physical hop distance 2 or 3, never disconnecting the graph.
//! Both are deterministic for a given seed (ChaCha8).

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::EdgeList;

/// [`random_grid`] links a node only to nodes at most this many ids away
/// (like a grid's buses, numbered along the feeders), which bounds the
/// mean degree it reaches (about 22 on large networks, less on small ones).
pub const GRID_WINDOW: usize = 16;

/// A connected physical network of `nodes` nodes with mean degree close to
/// `mean_degree` (at least 2, since it contains a spanning tree; at most
/// what [`GRID_WINDOW`] allows), seeded. Edges `u < v`, sorted, distinct.
///
/// # Example
/// ```
/// let g = cover_graph::random_grid(100, 3.0, 7);
/// assert!(g.edges.len() >= 99);
/// assert_eq!(g, cover_graph::random_grid(100, 3.0, 7));
/// ```
pub fn random_grid(nodes: usize, mean_degree: f64, seed: u64) -> EdgeList {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    const WINDOW: usize = GRID_WINDOW / 2;
    let mut edges: Vec<(u32, u32)> = Vec::with_capacity(nodes * 2);
    for k in 1..nodes {
        let lo = k.saturating_sub(WINDOW);
        let j = rng.random_range(lo..k);
        edges.push((j as u32, k as u32));
    }
    let target = ((mean_degree * nodes as f64 / 2.0).round() as usize).max(edges.len());
    let mut set: std::collections::HashSet<(u32, u32)> = edges.iter().copied().collect();
    let mut tries = 0usize;
    while set.len() < target && nodes > 2 && tries < 20 * nodes {
        tries += 1;
        let k = rng.random_range(0..nodes);
        let off = rng.random_range(2..=2 * WINDOW);
        let j = k + off;
        if j >= nodes {
            continue;
        }
        set.insert((k as u32, j as u32));
    }
    edges = set.into_iter().collect();
    edges.sort_unstable();
    EdgeList { edges }
}

/// A communication network derived from the (undirected, connected)
/// physical edge list `phys` with similarity close to `similarity`: it has
/// as many edges as `phys`, and `r = round((1 - similarity) |E_p|)` of them
/// are replaced by edges to nodes at physical distance 2 or 3 (seeded
/// order; a replacement that could disconnect the graph is not taken).
/// If `phys` is connected, so is the result.
pub fn rewire_communication(nodes: usize, phys: &EdgeList, similarity: f64, seed: u64) -> EdgeList {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut padj: Vec<Vec<u32>> = vec![Vec::new(); nodes];
    let mut pe: Vec<(u32, u32)> = phys
        .edges
        .iter()
        .filter(|e| e.0 != e.1)
        .map(|&(a, b)| (a.min(b), a.max(b)))
        .collect();
    pe.sort_unstable();
    pe.dedup();
    for &(a, b) in &pe {
        padj[a as usize].push(b);
        padj[b as usize].push(a);
    }
    let mut cadj = padj.clone();
    let r = ((1.0 - similarity.clamp(0.0, 1.0)) * pe.len() as f64).round() as usize;
    let mut order = pe.clone();
    order.shuffle(&mut rng);
    let mut done = 0;
    let mut dist = vec![u8::MAX; nodes];
    let mut seen = vec![0u32; nodes];
    let mut stamp = 0u32;
    for &(a, b) in &order {
        if done >= r {
            break;
        }
        let (u, v) = if rng.random_bool(0.5) { (a, b) } else { (b, a) };
        // candidates: physical distance 2 or 3 from u, not comm neighbours of u
        let mut cands = Vec::new();
        let mut frontier = vec![u];
        let mut touched = vec![u];
        dist[u as usize] = 0;
        for d in 1..=3u8 {
            let mut next = Vec::new();
            for &x in &frontier {
                for &y in &padj[x as usize] {
                    if dist[y as usize] == u8::MAX {
                        dist[y as usize] = d;
                        touched.push(y);
                        next.push(y);
                        if d >= 2 && !cadj[u as usize].contains(&y) {
                            cands.push(y);
                        }
                    }
                }
            }
            frontier = next;
        }
        for t in touched {
            dist[t as usize] = u8::MAX;
        }
        cands.sort_unstable();
        cands.shuffle(&mut rng);
        for &w in cands.iter().take(4) {
            stamp += 1;
            if still_connected(&cadj, u, v, w, &mut seen, stamp) {
                cadj[u as usize].retain(|&x| x != v);
                cadj[v as usize].retain(|&x| x != u);
                cadj[u as usize].push(w);
                cadj[w as usize].push(u);
                done += 1;
                break;
            }
        }
    }
    let mut edges: Vec<(u32, u32)> = (0..nodes)
        .flat_map(|i| {
            cadj[i]
                .iter()
                .filter(move |&&j| j as usize > i)
                .map(move |&j| (i as u32, j))
        })
        .collect();
    edges.sort_unstable();
    EdgeList { edges }
}

/// Whether `v` still reaches `u` after removing edge `u-v` and adding
/// `u-w`, by a BFS from `v` with a budget; `false` (reject) if the budget
/// runs out.
fn still_connected(adj: &[Vec<u32>], u: u32, v: u32, w: u32, seen: &mut [u32], stamp: u32) -> bool {
    const BUDGET: usize = 4096;
    let mut queue = vec![v];
    seen[v as usize] = stamp;
    let mut head = 0;
    while head < queue.len() && queue.len() < BUDGET {
        let x = queue[head];
        head += 1;
        let extra = if x == w { Some(u) } else { None };
        for &y in adj[x as usize].iter().chain(extra.iter()) {
            if (x == v && y == u) || seen[y as usize] == stamp {
                continue;
            }
            if y == u {
                return true;
            }
            seen[y as usize] = stamp;
            queue.push(y);
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{similarity, CommNetwork, PhysicalNetwork};

    #[test]
    fn rewired_network_is_connected_and_near_target_similarity() {
        for &(n, s) in &[(50usize, 0.85), (500, 0.5), (2000, 0.7), (300, 1.0)] {
            let p = random_grid(n, 3.0, 3);
            let c = rewire_communication(n, &p, s, 4);
            let pn = PhysicalNetwork::from_edges(n, &p, false).unwrap();
            let cn = CommNetwork::from_edges(n, &c).expect("connected");
            let got = similarity(&pn, &cn);
            assert!((got - s).abs() < 0.03, "n={n} target {s} got {got}");
            let mean_deg = 2.0 * p.edges.len() as f64 / n as f64;
            assert!((mean_deg - 3.0).abs() < 0.2, "mean degree {mean_deg}");
        }
    }
}
