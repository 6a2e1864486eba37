//! Breadth-first shortest paths and induced connectivity in the
//! communication network (MODEL.md §3).
//!
//! The BFS visits neighbours in increasing index and a node's parent is the
//! node that discovered it first, so the tree (and every path `Pa(i, j)`) is
//! unique. All functions take a [`BfsScratch`] that is reused across calls:
//! a call costs time proportional to the part of the graph it visits, never
//! `O(N)` for a reset.

use crate::CommNetwork;

/// Reusable work space for the searches of this module, sized for one
/// network. Generation stamps make each search start clean in `O(1)`.
///
/// A node's stamps and parent sit side by side, since a search touches
/// them together at every discovery: on the 25,000-bus grid this made the
/// paper's phase 1 faster than separate arrays did.
#[derive(Debug, Clone)]
pub struct BfsScratch {
    slots: Vec<Slot>,
    generation: u32,
    /// the stamp of the current backward search ([`path_union`])
    back: u32,
    queue: Vec<u32>,
    /// where each level of the forward search starts in `queue` (and,
    /// last, where the level being built starts)
    levels: Vec<usize>,
    back_queue: Vec<u32>,
    back_levels: Vec<usize>,
}

/// One node's part of a [`BfsScratch`].
#[derive(Debug, Clone, Copy, Default)]
struct Slot {
    /// `== generation`: discovered in the current search
    seen: u32,
    /// `== generation`: a target of the current search
    target: u32,
    /// `== generation`: already written to the union
    out: u32,
    /// the node it was discovered from
    parent: u32,
    /// `== back`: discovered by the current backward search
    back_seen: u32,
    /// its distance to the backward search's target
    back_dist: u32,
}

impl BfsScratch {
    /// Work space for networks of up to `nodes` nodes.
    pub fn new(nodes: usize) -> Self {
        BfsScratch {
            slots: vec![Slot::default(); nodes],
            generation: 0,
            back: 0,
            queue: Vec::new(),
            levels: Vec::new(),
            back_queue: Vec::new(),
            back_levels: Vec::new(),
        }
    }

    fn next_generation(&mut self) -> u32 {
        if self.generation == u32::MAX {
            self.slots.fill(Slot::default());
            self.generation = 0;
            self.back = 0;
        }
        self.generation += 1;
        self.generation
    }

    fn next_back(&mut self) -> u32 {
        if self.back == u32::MAX {
            for slot in &mut self.slots {
                slot.back_seen = 0;
            }
            self.back = 0;
        }
        self.back += 1;
        self.back
    }
}

/// The union of the BFS-tree paths `Pa(source, j)` over `j ∈ targets`
/// (both ends included), written sorted into `out`.
///
/// MODEL.md §3's tree (neighbours visited in increasing index, the first
/// discoverer is the parent) visits each level in the lexicographic order
/// of the tree paths, so `Pa(s, j)` is the lexicographically smallest
/// shortest path from `s` to `j`. That lets the search meet in the middle:
/// the BFS from `s` (shared by all targets, always whole levels) and, for
/// a target it has not reached, a BFS back from the target, each step
/// growing the smaller frontier. When they meet, with the forward search
/// at radius `A` and the backward one at `B`, `d(s, j) = A + B` and the
/// path crosses level `A` at the first node of that level (in visiting
/// order) that the backward search reached; from there it continues to
/// the smallest-index neighbour one step closer to `j`. Far targets cost
/// two balls of half the radius instead of one of the whole: on the
/// 25,000-bus grid, whose balls grow like `r^2.8`, 3 times fewer
/// discoveries in phase 1 (the same sets; checked against the plain tree
/// of [`shortest_path`] in the property tests).
///
/// Targets unreachable from `source` (impossible in a valid, connected
/// [`CommNetwork`]) are left out.
///
/// # Complexity
/// Time proportional to the nodes and edges the two searches visit.
///
/// # Example
/// ```
/// use cover_graph::{path_union, BfsScratch, CommNetwork, EdgeList};
/// // 0 - 1 - 2 - 3 and 0 - 4 - 3: BFS from 0 discovers 1 and 4, then 2
/// // (from 1) and 3 (from 4), so Pa(0, 3) = {0, 4, 3}.
/// let c = CommNetwork::from_edges(5, &EdgeList { edges: vec![(0, 1), (1, 2), (2, 3), (0, 4), (4, 3)] }).unwrap();
/// let mut s = BfsScratch::new(5);
/// let mut out = Vec::new();
/// path_union(&c, 0, &[3], &mut s, &mut out);
/// assert_eq!(out, vec![0, 3, 4]);
/// path_union(&c, 0, &[2, 3], &mut s, &mut out);
/// assert_eq!(out, vec![0, 1, 2, 3, 4]);
/// ```
pub fn path_union(
    comm: &CommNetwork,
    source: u32,
    targets: &[u32],
    scratch: &mut BfsScratch,
    out: &mut Vec<u32>,
) {
    out.clear();
    let g = scratch.next_generation();
    let s = source as usize;
    scratch.slots[s].seen = g;
    scratch.slots[s].parent = source;
    scratch.slots[s].out = g;
    scratch.queue.clear();
    scratch.queue.push(source);
    scratch.levels.clear();
    scratch.levels.extend([0, 1]);
    out.push(source);
    for &t in targets {
        if scratch.slots[t as usize].seen != g {
            let b = scratch.next_back();
            if let Some(m) = meet(comm, t, g, b, scratch) {
                continue_to(comm, m, t, b, g, scratch, out);
            }
        }
        if scratch.slots[t as usize].seen == g {
            tree_path_to(t, g, scratch, out);
        }
    }
    out.sort_unstable();
}

/// Grows the forward search (stamp `g`) and a backward one from `t`
/// (stamp `b`), the smaller frontier first, until they meet. Returns
/// `None` if the forward search reaches `t` itself (its tree path is then
/// known) or one side runs out (`t` unreachable); otherwise the node where
/// `Pa(s, t)` crosses the forward search's last level.
fn meet(comm: &CommNetwork, t: u32, g: u32, b: u32, sc: &mut BfsScratch) -> Option<u32> {
    sc.slots[t as usize].back_seen = b;
    sc.slots[t as usize].back_dist = 0;
    sc.back_queue.clear();
    sc.back_queue.push(t);
    sc.back_levels.clear();
    sc.back_levels.extend([0, 1]);
    loop {
        let forward = frontier(&sc.queue, &sc.levels);
        let backward = frontier(&sc.back_queue, &sc.back_levels);
        if forward.is_empty() || backward.is_empty() {
            return None;
        }
        if forward.len() <= backward.len() {
            let met = grow_forward(comm, g, b, sc);
            if sc.slots[t as usize].seen == g {
                return None;
            }
            if met {
                break;
            }
        } else if grow_backward(comm, g, b, sc) {
            break;
        }
    }
    // the first node of the last forward level that the backward search
    // reached (every such node is at distance B from t)
    let last = frontier(&sc.queue, &sc.levels);
    last.iter()
        .copied()
        .find(|&v| sc.slots[v as usize].back_seen == b)
}

/// The last complete level of a search.
fn frontier<'q>(queue: &'q [u32], levels: &[usize]) -> &'q [u32] {
    &queue[levels[levels.len() - 2]..levels[levels.len() - 1]]
}

/// One more whole level of the forward search; whether it reached a node
/// of the backward search `b`.
fn grow_forward(comm: &CommNetwork, g: u32, b: u32, sc: &mut BfsScratch) -> bool {
    let (from, to) = (
        sc.levels[sc.levels.len() - 2],
        sc.levels[sc.levels.len() - 1],
    );
    let mut met = false;
    for k in from..to {
        let u = sc.queue[k];
        for &v in comm.neighbors(u as usize) {
            let slot = &mut sc.slots[v as usize];
            if slot.seen != g {
                slot.seen = g;
                slot.parent = u;
                met |= slot.back_seen == b;
                sc.queue.push(v);
            }
        }
    }
    sc.levels.push(sc.queue.len());
    met
}

/// One more whole level of the backward search `b`; whether it reached a
/// node of the forward search.
fn grow_backward(comm: &CommNetwork, g: u32, b: u32, sc: &mut BfsScratch) -> bool {
    let n = sc.back_levels.len();
    let (from, to) = (sc.back_levels[n - 2], sc.back_levels[n - 1]);
    let dist = (n - 1) as u32;
    let mut met = false;
    for k in from..to {
        let u = sc.back_queue[k];
        for &v in comm.neighbors(u as usize) {
            let slot = &mut sc.slots[v as usize];
            if slot.back_seen != b {
                slot.back_seen = b;
                slot.back_dist = dist;
                met |= slot.seen == g;
                sc.back_queue.push(v);
            }
        }
    }
    sc.back_levels.push(sc.back_queue.len());
    met
}

/// Adds the tree path from `v` back to the source (up to the first node
/// already in `out`).
fn tree_path_to(v: u32, g: u32, sc: &mut BfsScratch, out: &mut Vec<u32>) {
    let mut v = v as usize;
    while sc.slots[v].out != g {
        sc.slots[v].out = g;
        out.push(v as u32);
        v = sc.slots[v].parent as usize;
    }
}

/// Adds `Pa(s, t)` through the meeting node `m`: the tree path to `m`,
/// then, step by step, the smallest-index neighbour one step closer to
/// `t` (the lexicographically smallest way on).
fn continue_to(
    comm: &CommNetwork,
    m: u32,
    t: u32,
    b: u32,
    g: u32,
    sc: &mut BfsScratch,
    out: &mut Vec<u32>,
) {
    tree_path_to(m, g, sc, out);
    let mut u = m;
    while u != t {
        let closer = sc.slots[u as usize].back_dist - 1;
        u = comm
            .neighbors(u as usize)
            .iter()
            .copied()
            .find(|&w| {
                let slot = &sc.slots[w as usize];
                slot.back_seen == b && slot.back_dist == closer
            })
            .expect("a node of the backward search has a neighbour one step closer");
        let slot = &mut sc.slots[u as usize];
        if slot.out != g {
            slot.out = g;
            out.push(u);
        }
    }
}

/// The BFS tree of `source` over the whole network: `parent[v]`, with
/// `parent[source] = source` and `None` for unreachable nodes.
pub fn bfs_tree(comm: &CommNetwork, source: u32) -> Vec<Option<u32>> {
    let mut parent = vec![None; comm.nodes()];
    parent[source as usize] = Some(source);
    let mut queue = std::collections::VecDeque::from([source]);
    while let Some(u) = queue.pop_front() {
        for &v in comm.neighbors(u as usize) {
            if parent[v as usize].is_none() {
                parent[v as usize] = Some(u);
                queue.push_back(v);
            }
        }
    }
    parent
}

/// The node sequence of the tree path `Pa(i, j)` from `i` to `j`, or `None`
/// if `j` is unreachable.
pub fn shortest_path(comm: &CommNetwork, i: u32, j: u32) -> Option<Vec<u32>> {
    let parent = bfs_tree(comm, i);
    let mut path = vec![j];
    let mut v = j;
    while v != i {
        v = parent[v as usize]?;
        path.push(v);
    }
    path.reverse();
    Some(path)
}

/// Whether `nodes` (distinct ids) minus `skip` induce a connected subgraph
/// of the communication network. The empty set counts as connected.
///
/// # Complexity
/// `O(sum of the degrees of the nodes)`.
///
/// # Example
/// ```
/// use cover_graph::{induced_connected, BfsScratch, CommNetwork, EdgeList};
/// let c = CommNetwork::from_edges(3, &EdgeList { edges: vec![(0, 1), (1, 2)] }).unwrap();
/// let mut s = BfsScratch::new(3);
/// assert!(induced_connected(&c, &[0, 1, 2], None, &mut s));
/// assert!(!induced_connected(&c, &[0, 2], None, &mut s));
/// assert!(!induced_connected(&c, &[0, 1, 2], Some(1), &mut s));
/// ```
pub fn induced_connected(
    comm: &CommNetwork,
    nodes: &[u32],
    skip: Option<u32>,
    scratch: &mut BfsScratch,
) -> bool {
    if nodes.len() <= 3 {
        return small_connected(comm, nodes, skip);
    }
    let g = scratch.next_generation();
    let mut count = 0usize;
    let mut first = None;
    let slots = &mut scratch.slots;
    for &v in nodes {
        if Some(v) != skip {
            slots[v as usize].target = g;
            count += 1;
            first.get_or_insert(v);
        }
    }
    let Some(first) = first else { return true };
    let queue = &mut scratch.queue;
    queue.clear();
    queue.push(first);
    slots[first as usize].seen = g;
    let mut head = 0;
    while head < queue.len() {
        let u = queue[head];
        head += 1;
        for &v in comm.neighbors(u as usize) {
            let slot = &mut slots[v as usize];
            if slot.target == g && slot.seen != g {
                slot.seen = g;
                queue.push(v);
            }
        }
    }
    queue.len() == count
}

/// [`induced_connected`] for a sorted set: whether the ascending,
/// distinct `nodes` minus `skip` induce a connected subgraph of the
/// communication network. The work space `work` is of the set's size,
/// not the network's (a neighbour is found in the set by binary search):
/// checking every set of a cover needs no node-indexed array, whose first
/// touch costs more than the search on a grid's small sets.
///
/// # Example
/// ```
/// use cover_graph::{sorted_set_connected, CommNetwork, EdgeList};
/// let c = CommNetwork::from_edges(5, &EdgeList { edges: vec![(0, 1), (1, 2), (2, 3), (3, 4)] }).unwrap();
/// let mut work = Vec::new();
/// assert!(sorted_set_connected(&c, &[0, 1, 2, 3], None, &mut work));
/// assert!(!sorted_set_connected(&c, &[0, 1, 2, 3], Some(1), &mut work));
/// assert!(!sorted_set_connected(&c, &[0, 1, 3, 4], None, &mut work));
/// ```
pub fn sorted_set_connected(
    comm: &CommNetwork,
    nodes: &[u32],
    skip: Option<u32>,
    work: &mut Vec<u32>,
) -> bool {
    if nodes.len() <= 3 {
        return small_connected(comm, nodes, skip);
    }
    let len = nodes.len();
    let skipped = skip.and_then(|v| nodes.binary_search(&v).ok());
    let count = len - usize::from(skipped.is_some());
    // `work[..len]`: 1 for a position found (or skipped), then the stack
    work.clear();
    work.resize(len, 0);
    if let Some(k) = skipped {
        work[k] = 1;
    }
    let first = usize::from(skipped == Some(0));
    work[first] = 1;
    work.push(first as u32);
    let (lo, hi) = (nodes[0], nodes[len - 1]);
    let mut found = 1;
    while work.len() > len {
        let k = work.pop().unwrap_or_default() as usize;
        for &v in comm.neighbors(nodes[k] as usize) {
            if v < lo || v > hi {
                continue;
            }
            if let Ok(q) = nodes.binary_search(&v) {
                if work[q] == 0 {
                    work[q] = 1;
                    found += 1;
                    work.push(q as u32);
                }
            }
        }
    }
    found == count
}

/// Work space of [`cut_nodes`], reused from set to set.
#[derive(Debug, Clone, Default)]
pub struct CutScratch {
    start: Vec<usize>,
    adj: Vec<u32>,
    order: Vec<u32>,
    low: Vec<u32>,
    parent: Vec<u32>,
    next: Vec<usize>,
    stack: Vec<u32>,
    cut: Vec<bool>,
}

impl CutScratch {
    /// After [`cut_nodes`] found the set connected: whether the rest is
    /// disconnected without the set's `k`-th node.
    pub fn is_cut(&self, k: usize) -> bool {
        self.cut[k]
    }
}

/// The cut nodes of a sorted set: whether the ascending, distinct `nodes`
/// induce a connected subgraph of the communication network and, if so,
/// for every position `k` ([`CutScratch::is_cut`]) whether the rest is
/// disconnected without `nodes[k]`: the articulation points of the
/// induced subgraph, by Tarjan's depth-first search. One search answers
/// for every node of the set what [`sorted_set_connected`] with `skip`
/// answers for one.
///
/// # Example
/// ```
/// use cover_graph::{cut_nodes, CommNetwork, CutScratch, EdgeList};
/// // a path 0 - 1 - 2 - 3 and a triangle 3 - 4 - 5
/// let e = EdgeList { edges: vec![(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (3, 5)] };
/// let c = CommNetwork::from_edges(6, &e).unwrap();
/// let mut s = CutScratch::default();
/// assert!(cut_nodes(&c, &[0, 1, 2, 3, 4, 5], &mut s));
/// let cuts: Vec<bool> = (0..6).map(|k| s.is_cut(k)).collect();
/// assert_eq!(cuts, vec![false, true, true, true, false, false]);
/// assert!(!cut_nodes(&c, &[0, 2], &mut s));
/// ```
pub fn cut_nodes(comm: &CommNetwork, nodes: &[u32], sc: &mut CutScratch) -> bool {
    let len = nodes.len();
    if len == 0 {
        sc.cut.clear();
        return true;
    }
    // the induced subgraph over positions, as compressed rows
    sc.start.clear();
    sc.adj.clear();
    sc.start.push(0);
    let (lo, hi) = (nodes[0], nodes[len - 1]);
    for &u in nodes {
        for &v in comm.neighbors(u as usize) {
            if v >= lo && v <= hi {
                if let Ok(q) = nodes.binary_search(&v) {
                    sc.adj.push(q as u32);
                }
            }
        }
        sc.start.push(sc.adj.len());
    }
    // iterative depth-first search from position 0: discovery order,
    // lowest order reached through one back edge, the next row entry
    const NONE: u32 = u32::MAX;
    reset(&mut sc.order, len, NONE);
    reset(&mut sc.low, len, 0);
    reset(&mut sc.parent, len, NONE);
    reset(&mut sc.cut, len, false);
    sc.next.clear();
    sc.next.extend_from_slice(&sc.start[..len]);
    let (mut time, mut root_children) = (1u32, 0);
    sc.order[0] = 0;
    sc.stack.clear();
    sc.stack.push(0);
    while let Some(&u) = sc.stack.last() {
        let u = u as usize;
        if sc.next[u] < sc.start[u + 1] {
            let w = sc.adj[sc.next[u]] as usize;
            sc.next[u] += 1;
            if sc.order[w] == NONE {
                (sc.order[w], sc.low[w], sc.parent[w]) = (time, time, u as u32);
                time += 1;
                root_children += usize::from(u == 0);
                sc.stack.push(w as u32);
            } else if w as u32 != sc.parent[u] {
                sc.low[u] = sc.low[u].min(sc.order[w]);
            }
        } else {
            sc.stack.pop();
            let p = sc.parent[u];
            if p != NONE {
                let p = p as usize;
                sc.low[p] = sc.low[p].min(sc.low[u]);
                if p != 0 && sc.low[u] >= sc.order[p] {
                    sc.cut[p] = true;
                }
            }
        }
    }
    sc.cut[0] = root_children >= 2;
    time as usize == len
}

/// `v` cleared to `len` copies of `x`.
fn reset<T: Copy>(v: &mut Vec<T>, len: usize, x: T) {
    v.clear();
    v.resize(len, x);
}

/// [`induced_connected`] for at most three nodes, without a search: one or
/// no node is connected, two need their edge, three need two of their
/// three edges. (Most cover sets of a grid have two or three nodes.)
fn small_connected(comm: &CommNetwork, nodes: &[u32], skip: Option<u32>) -> bool {
    let mut kept = [0u32; 3];
    let mut k = 0;
    for &v in nodes {
        if Some(v) != skip {
            kept[k] = v;
            k += 1;
        }
    }
    let edge = |a: u32, b: u32| comm.neighbors(a as usize).binary_search(&b).is_ok();
    match kept[..k] {
        [a, b] => edge(a, b),
        [a, b, c] => {
            usize::from(edge(a, b)) + usize::from(edge(a, c)) + usize::from(edge(b, c)) >= 2
        }
        _ => true,
    }
}
