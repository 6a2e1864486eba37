//! Rebuilding a set from its unique requirement pairs.

use super::*;

/// Scratch of [`rebuild_avoiding`]: the unique pairs of the set at hand
/// (see [`unique_pairs`]) and the grouping's buffers.
#[derive(Default)]
pub(super) struct RebuildScratch {
    pub(super) unique: Vec<(u32, u32)>,
    /// the nodes of the unique pairs (ascending) and the pairs as indices
    /// into it
    pub(super) nodes: Vec<u32>,
    pub(super) edges: Vec<(u32, u32)>,
    pub(super) with_w: Vec<u32>,
    /// union-find over `nodes` (a root is its group's first node), which
    /// nodes have a pair not at the avoided node, and the groups' lists
    pub(super) root: Vec<usize>,
    pub(super) active: Vec<bool>,
    pub(super) head: Vec<usize>,
    pub(super) tail: Vec<usize>,
    pub(super) next: Vec<usize>,
    /// (group root, node), sorted: the groups one after another
    pub(super) grouped: Vec<(usize, u32)>,
    /// the terminals of the group at hand
    pub(super) terminals: Vec<u32>,
    /// the change of `D` per node under the rebuild at hand (zero
    /// elsewhere), and the nodes it holds
    pub(super) change: Vec<i64>,
    pub(super) touched: Vec<u32>,
}

impl RebuildScratch {
    /// The unique pairs of set `p` (see [`unique_pairs`]) and their
    /// nodes, for every rebuild of `p`.
    pub(super) fn prepare(&mut self, req: &Requirement, cover: &Cover, p: u32) {
        unique_pairs(req, cover, p, &mut self.unique);
        self.nodes.clear();
        for &(a, b) in &self.unique {
            self.nodes.push(a);
            self.nodes.push(b);
        }
        self.nodes.sort_unstable();
        self.nodes.dedup();
        let nodes = &self.nodes;
        let at = |v: u32| nodes.binary_search(&v).expect("an endpoint") as u32;
        self.edges.clear();
        self.edges
            .extend(self.unique.iter().map(|&(a, b)| (at(a), at(b))));
    }

    /// Adds `by` to the change of `D(v)`; whether `v` stays below `dmax`.
    pub(super) fn lift(&mut self, cover: &Cover, v: u32, by: i64, dmax: usize) -> bool {
        let c = &mut self.change[v as usize];
        if *c == 0 {
            self.touched.push(v);
        }
        *c += by;
        cover.d(v as usize) as i64 + *c < dmax as i64
    }

    /// Every change back to zero.
    pub(super) fn reset(&mut self) {
        for &v in &self.touched {
            self.change[v as usize] = 0;
        }
        self.touched.clear();
    }
}

/// The replacement of set `p ∋ w` by sets that keep every pair only `p`
/// covers (`rs.unique`, from [`RebuildScratch::prepare`]): the pairs not
/// at `w` grouped by shared nodes, each group in a connected set avoiding
/// `w`; each pair at `w` in a shortest-path set of its own; a singleton
/// for a node only `p` held; into `out`. `false` if a group cannot avoid
/// `w` within the sizes allowed, if the new sets' squared sizes would sum
/// above `limit`, or if it would leave a node of `p` or of a new set at
/// `D >= dmax` (the searches stop early at the sizes that would, and the
/// rebuild at the first set that does).
#[allow(clippy::too_many_arguments)]
pub(super) fn rebuild_avoiding(
    comm: &cover_graph::CommNetwork,
    cover: &Cover,
    p: u32,
    w: u32,
    dmax: usize,
    limit: i64,
    (sc, rs): (&mut SteinerScratch, &mut RebuildScratch),
    out: &mut FlatSets,
) -> bool {
    if rs.change.len() < cover.nodes() {
        rs.change.resize(cover.nodes(), 0);
    }
    let ok = rebuild_within(comm, cover, p, w, dmax, limit, (sc, rs), out);
    rs.reset();
    ok
}

/// [`rebuild_avoiding`] with the changes of `D` left in `rs`.
#[allow(clippy::too_many_arguments)]
pub(super) fn rebuild_within(
    comm: &cover_graph::CommNetwork,
    cover: &Cover,
    p: u32,
    w: u32,
    dmax: usize,
    limit: i64,
    (sc, rs): (&mut SteinerScratch, &mut RebuildScratch),
    out: &mut FlatSets,
) -> bool {
    out.clear();
    let set = cover.set(p as usize);
    rs.with_w.clear();
    for &(a, b) in &rs.unique {
        if a == w || b == w {
            rs.with_w.push(if a == w { b } else { a });
        }
    }
    rs.with_w.sort_unstable();
    // groups of the pairs not at w: components of the graph they form
    pub(super) fn find(root: &mut [usize], mut x: usize) -> usize {
        while root[x] != x {
            root[x] = root[root[x]];
            x = root[x];
        }
        x
    }
    let k = rs.nodes.len();
    let wl = rs.nodes.binary_search(&w).ok();
    rs.root.clear();
    rs.root.extend(0..k);
    rs.active.clear();
    rs.active.resize(k, false);
    for &(a, b) in &rs.edges {
        let (a, b) = (a as usize, b as usize);
        if Some(a) == wl || Some(b) == wl {
            continue;
        }
        rs.active[a] = true;
        rs.active[b] = true;
        let (ra, rb) = (find(&mut rs.root, a), find(&mut rs.root, b));
        if ra != rb {
            rs.root[ra.max(rb)] = ra.min(rb);
        }
    }
    // by root (the group's smallest node), then node: the nodes with a pair
    // not at w, ascending, listed under their roots
    const NONE: usize = usize::MAX;
    for v in [&mut rs.head, &mut rs.tail, &mut rs.next] {
        v.clear();
        v.resize(k, NONE);
    }
    for x in 0..k {
        if !rs.active[x] {
            continue;
        }
        let r = find(&mut rs.root, x);
        if rs.head[r] == NONE {
            rs.head[r] = x;
        } else {
            let t = rs.tail[r];
            rs.next[t] = x;
        }
        rs.tail[r] = x;
    }
    rs.grouped.clear();
    for r in 0..k {
        let mut x = rs.head[r];
        while x != NONE {
            rs.grouped.push((r, rs.nodes[x]));
            x = rs.next[x];
        }
    }
    // every new set holds at least its terminals: a bound before searching
    let mut least = 4 * rs.with_w.len() as i64;
    let mut run = 0usize;
    for (k, g) in rs.grouped.iter().enumerate() {
        run += 1;
        if rs.grouped.get(k + 1).is_none_or(|h| h.0 != g.0) {
            least += (run * run) as i64;
            run = 0;
        }
    }
    if least > limit {
        return false;
    }
    // D after removing S and adding every new set at its least size (its
    // terminals), then raised to each new set's size as it is made: a
    // rebuild that leaves a node at dmax or above is rejected (at the worst
    // agent it would gain nothing, elsewhere lift an agent to the
    // maximum), so it ends as soon as one does
    for &v in set {
        if !rs.lift(cover, v, -(set.len() as i64), dmax) {
            return false;
        }
    }
    let mut k = 0;
    while k < rs.grouped.len() {
        let r = rs.grouped[k].0;
        let end = k + rs.grouped[k..].partition_point(|g| g.0 == r);
        for x in k..end {
            let v = rs.grouped[x].1;
            if !rs.lift(cover, v, (end - k) as i64, dmax) {
                return false;
            }
        }
        k = end;
    }
    for x in 0..rs.with_w.len() {
        let j = rs.with_w[x];
        if !rs.lift(cover, j, 2, dmax) || !rs.lift(cover, w, 2, dmax) {
            return false;
        }
    }
    // what the squared sizes may still add up to (beyond it the caller
    // rejects the rebuild), and the size it allows a set
    let mut left = limit;
    let size_cap = |left: i64| -> usize {
        let by_limit = if left == i64::MAX {
            usize::MAX
        } else {
            (left.max(0) as f64).sqrt() as usize
        };
        by_limit.min(dmax.saturating_sub(1))
    };
    // the largest size a new set with these terminals (counted at `least`
    // nodes so far) may take: each terminal must stay below dmax
    let safe_size = |rs: &RebuildScratch, terminals: &[u32], least: usize| -> usize {
        terminals
            .iter()
            .map(|&v| {
                let room = dmax as i64 - 1 - (cover.d(v as usize) as i64 + rs.change[v as usize]);
                (room + least as i64).max(0) as usize
            })
            .min()
            .unwrap_or(usize::MAX)
    };
    // the set just made, raised from `least` nodes at its terminals
    let raise = |rs: &mut RebuildScratch, set: &[u32], terminals: &[u32], least: usize| {
        let size = set.len() as i64;
        set.iter().all(|&v| {
            let counted = if terminals.binary_search(&v).is_ok() {
                least as i64
            } else {
                0
            };
            rs.lift(cover, v, size - counted, dmax)
        })
    };
    let mut terminals = std::mem::take(&mut rs.terminals);
    let mut k = 0;
    let ok = loop {
        if k >= rs.grouped.len() {
            break true;
        }
        let r = rs.grouped[k].0;
        terminals.clear();
        while k < rs.grouped.len() && rs.grouped[k].0 == r {
            terminals.push(rs.grouped[k].1);
            k += 1;
        }
        let g = terminals.len();
        let cap = size_cap(left).min(safe_size(rs, &terminals, g));
        let Some(size) = steiner_avoiding(comm, &terminals, Some(w), cap, sc, out) else {
            break false;
        };
        if !raise(rs, out.last(), &terminals, g) {
            break false;
        }
        left = left.saturating_sub((size * size) as i64);
    };
    rs.terminals = terminals;
    if !ok {
        return false;
    }
    // one small set per pair at w: the cheapest way to keep it
    for x in 0..rs.with_w.len() {
        let j = rs.with_w[x];
        let pair = [w.min(j), w.max(j)];
        let cap = size_cap(left).min(safe_size(rs, &pair, 2));
        let Some(size) = steiner_avoiding(comm, &pair, None, cap, sc, out) else {
            return false;
        };
        if !raise(rs, out.last(), &pair, 2) {
            return false;
        }
        left = left.saturating_sub((size * size) as i64);
    }
    // nodes only this set held need a set still
    let made = out.ends.len();
    for &v in set {
        if cover.memberships(v as usize).len() == 1
            && !out.iter().take(made).any(|s| s.binary_search(&v).is_ok())
        {
            out.push(&[v]);
            if !rs.lift(cover, v, 1, dmax) {
                return false;
            }
            left = left.saturating_sub(1);
        }
    }
    left >= 0
}
