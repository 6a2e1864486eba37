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
/// A node's stamps and parent sit side by side (one cache line holds four
/// nodes'), since a search touches them together at every discovery: on
/// the 25,000-bus grid this made the paper's phase 1 faster than four
/// separate arrays did.
#[derive(Debug, Clone)]
pub struct BfsScratch {
    slots: Vec<Slot>,
    generation: u32,
    queue: Vec<u32>,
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
}

impl BfsScratch {
    /// Work space for networks of up to `nodes` nodes.
    pub fn new(nodes: usize) -> Self {
        BfsScratch {
            slots: vec![Slot::default(); nodes],
            generation: 0,
            queue: Vec::new(),
        }
    }

    fn next_generation(&mut self) -> u32 {
        if self.generation == u32::MAX {
            self.slots.fill(Slot::default());
            self.generation = 0;
        }
        self.generation += 1;
        self.generation
    }
}

/// The union of the BFS-tree paths `Pa(source, j)` over `j ∈ targets`
/// (both ends included), written sorted into `out`.
///
/// The search stops as soon as every target has been discovered (a node's
/// parent is fixed at discovery, so later steps cannot change the paths).
///
/// Targets unreachable from `source` (impossible in a valid, connected
/// [`CommNetwork`]) are left out.
///
/// # Complexity
/// Time proportional to the nodes and edges visited before the last target
/// is found.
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
    let slots = &mut scratch.slots;
    let mut remaining = 0usize;
    for &t in targets {
        let slot = &mut slots[t as usize];
        if t != source && slot.target != g {
            slot.target = g;
            remaining += 1;
        }
    }
    slots[s].seen = g;
    slots[s].parent = source;
    let queue = &mut scratch.queue;
    queue.clear();
    queue.push(source);
    let mut head = 0;
    'search: while remaining > 0 && head < queue.len() {
        let u = queue[head];
        head += 1;
        for &v in comm.neighbors(u as usize) {
            let slot = &mut slots[v as usize];
            if slot.seen != g {
                slot.seen = g;
                slot.parent = u;
                queue.push(v);
                if slot.target == g {
                    remaining -= 1;
                    if remaining == 0 {
                        break 'search;
                    }
                }
            }
        }
    }
    slots[s].out = g;
    out.push(source);
    for &t in targets {
        let mut v = t as usize;
        if slots[v].seen != g {
            continue;
        }
        while slots[v].out != g {
            slots[v].out = g;
            out.push(v as u32);
            v = slots[v].parent as usize;
        }
    }
    out.sort_unstable();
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
