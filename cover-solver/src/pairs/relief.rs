//! Relieving the worst agent: the requirement adjacency and the Steiner
//! sets that avoid it.

use super::*;

/// Undirected requirement adjacency: `b` in `row(a)` when `a ∈ N_b` or
/// `b ∈ N_a` (rows sorted), stored flat.
pub(super) struct Requirement {
    pub(super) start: Vec<usize>,
    pub(super) adj: Vec<u32>,
}

impl Requirement {
    pub(super) fn row(&self, a: u32) -> &[u32] {
        &self.adj[self.start[a as usize]..self.start[a as usize + 1]]
    }
}

pub(super) fn requirement_adjacency(nodes: usize, pairs: &[(u32, u32)]) -> Requirement {
    let mut start = vec![0usize; nodes + 1];
    for &(a, b) in pairs {
        start[a as usize + 1] += 1;
        start[b as usize + 1] += 1;
    }
    for v in 0..nodes {
        start[v + 1] += start[v];
    }
    // distinct, as the pairs are; each row sorted below
    let mut fill = start.clone();
    let mut adj = vec![0u32; start[nodes]];
    for &(a, b) in pairs {
        adj[fill[a as usize]] = b;
        fill[a as usize] += 1;
        adj[fill[b as usize]] = a;
        fill[b as usize] += 1;
    }
    for v in 0..nodes {
        adj[start[v]..start[v + 1]].sort_unstable();
    }
    Requirement { start, adj }
}

/// Scratch of [`steiner_avoiding`]: BFS marks and parents (`stamp`
/// marks the current search), tree and terminal membership (`tree_stamp`
/// marks the current tree), and the queue; sized for the network once,
/// reused by every search.
pub(super) struct SteinerScratch {
    pub(super) mark: Vec<u32>,
    pub(super) parent: Vec<u32>,
    pub(super) stamp: u32,
    pub(super) in_tree: Vec<u32>,
    pub(super) tree_stamp: u32,
    /// the terminals of the current search (stamped like `in_tree`)
    pub(super) terminal: Vec<u32>,
    pub(super) queue: Vec<(u32, usize)>,
}

impl SteinerScratch {
    pub(super) fn new(nodes: usize) -> Self {
        SteinerScratch {
            mark: vec![0; nodes],
            parent: vec![u32::MAX; nodes],
            stamp: 0,
            in_tree: vec![0; nodes],
            tree_stamp: 0,
            terminal: vec![0; nodes],
            queue: Vec::new(),
        }
    }
}

/// Sets stored one after another (no allocation per set once grown).
#[derive(Default)]
pub(super) struct FlatSets {
    pub(super) nodes: Vec<u32>,
    /// where each set ends in `nodes`
    pub(super) ends: Vec<usize>,
}

impl FlatSets {
    pub(super) fn clear(&mut self) {
        self.nodes.clear();
        self.ends.clear();
    }

    pub(super) fn iter(&self) -> impl Iterator<Item = &[u32]> {
        let starts = std::iter::once(0).chain(self.ends.iter().copied());
        starts.zip(&self.ends).map(|(a, &b)| &self.nodes[a..b])
    }

    pub(super) fn push(&mut self, set: &[u32]) {
        self.nodes.extend_from_slice(set);
        self.ends.push(self.nodes.len());
    }

    /// The set pushed last (empty if none).
    pub(super) fn last(&self) -> &[u32] {
        let end = self.ends.last().copied().unwrap_or(0);
        let start = self.ends.len().checked_sub(2).map_or(0, |k| self.ends[k]);
        &self.nodes[start..end]
    }

    /// The sum of the squared set sizes.
    pub(super) fn squares(&self) -> i64 {
        self.iter().map(|s| (s.len() * s.len()) as i64).sum()
    }
}

/// A connected set containing `terminals` (sorted, non-empty) and not
/// `avoid`, of at most `max_size` nodes, appended (sorted) to `out`: grown
/// from the first terminal by shortest communication paths to the nearest
/// terminal not yet reached. Its size, or `None` (and `out` unchanged) if
/// `avoid` separates them or the set would exceed `max_size` (the search
/// never looks farther than that).
pub(super) fn steiner_avoiding(
    comm: &cover_graph::CommNetwork,
    terminals: &[u32],
    avoid: Option<u32>,
    max_size: usize,
    sc: &mut SteinerScratch,
    out: &mut FlatSets,
) -> Option<usize> {
    if terminals.len() > max_size {
        return None;
    }
    sc.tree_stamp += 1;
    let t = sc.tree_stamp;
    let start = out.nodes.len();
    out.nodes.push(terminals[0]);
    sc.in_tree[terminals[0] as usize] = t;
    for &v in terminals {
        sc.terminal[v as usize] = t;
    }
    let mut left = terminals.len() - 1;
    while left > 0 {
        sc.stamp += 1;
        let g = sc.stamp;
        sc.queue.clear();
        for &v in &out.nodes[start..] {
            sc.mark[v as usize] = g;
            sc.parent[v as usize] = u32::MAX;
            sc.queue.push((v, 0usize));
        }
        let size = out.nodes.len() - start;
        let mut head = 0;
        let mut found = None;
        'bfs: while head < sc.queue.len() {
            let (u, depth) = sc.queue[head];
            head += 1;
            // a path through a new node at depth + 1, plus one node for each
            // terminal still to join, must fit in max_size
            if size + depth + left > max_size {
                continue;
            }
            for &v in comm.neighbors(u as usize) {
                if Some(v) == avoid || sc.mark[v as usize] == g {
                    continue;
                }
                sc.mark[v as usize] = g;
                sc.parent[v as usize] = u;
                if sc.terminal[v as usize] == t {
                    found = Some(v);
                    break 'bfs;
                }
                sc.queue.push((v, depth + 1));
            }
        }
        let Some(mut v) = found else {
            out.nodes.truncate(start);
            return None;
        };
        while v != u32::MAX && sc.in_tree[v as usize] != t {
            sc.in_tree[v as usize] = t;
            out.nodes.push(v);
            v = sc.parent[v as usize];
        }
        // the search stops at the first terminal it meets, so the path's
        // interior holds none: one terminal joins per round
        left -= 1;
    }
    out.nodes[start..].sort_unstable();
    out.ends.push(out.nodes.len());
    Some(out.nodes.len() - start)
}

/// Lowers the worst agent's dimension while it can: for an agent `w` with
/// the largest `D(P_w)`, every set `S ∋ w` and every node `u ∈ S` give a
/// candidate rebuild of `S` without `u` from the pairs only `S` covers —
/// those not at `u` in connected sets that avoid `u`, one per group of
/// pairs sharing nodes, those at `u` in a set of their own (with `u = w`
/// this takes `w` out of `S`; with another `u` it shrinks a set of `w`;
/// the total takes only `u = w`, the mixed objective both, the worst-agent
/// objective and the budget first `u = w` until stuck, then both, so that
/// the maximum ends no higher than with `u = w` alone). Of the rebuilds
/// under which `w` gains and no agent reaches the old maximum, the one
/// that adds the fewest observer states is applied; with none, two sets of
/// `P_w` may be merged (`allow_merges`). Each applied change lowers the
/// maximum or the number of agents at it, so this ends.
///
/// For the mixed objective the changes go in rounds: a round runs until the
/// maximum drops (every agent at it relieved) and is kept only if the
/// objective is then lower than before the round; otherwise the cover is
/// left as the round found it and the relief ends. (Judged change by
/// change, relieving one of two agents at the maximum only costs states.)
///
/// The nodes of every set changed (also of those taken back) are marked in
/// the result.
pub(super) fn relieve_worst(
    problem: &CoverProblem<'_>,
    req: &Requirement,
    cover: &mut Cover,
    allow_merges: bool,
    objective: CoverObjective,
) -> Vec<bool> {
    let n = problem.nodes();
    if n == 0 {
        return Vec::new();
    }
    let mut scratch = ReliefScratch {
        steiner: SteinerScratch::new(n),
        rebuild: RebuildScratch::default(),
        candidate: FlatSets::default(),
        best: FlatSets::default(),
        counts: SetCounts::default(),
        touched: vec![false; n],
    };
    // the total keeps only changes that cost nothing: moves at `w` alone
    // (shrinking sets never paid there); the worst agent first takes those,
    // then shrinks, so it ends no higher than with moves at `w` alone
    let phases: &[bool] = match objective {
        CoverObjective::Total => &[false],
        CoverObjective::Mix(_) => &[true],
        CoverObjective::Max | CoverObjective::Budget(_) => &[false, true],
    };
    for &shrink in phases {
        let moves = ReliefMoves {
            merges: allow_merges,
            shrink,
        };
        relief_rounds(problem, req, cover, objective, moves, &mut scratch);
    }
    scratch.touched
}

/// The changes [`relief_step`] may make besides taking the worst agent out
/// of one of its sets.
#[derive(Clone, Copy)]
pub(super) struct ReliefMoves {
    /// merge two sets of the worst agent when no rebuild helps
    pub(super) merges: bool,
    /// rebuild a set of the worst agent without another of its nodes
    pub(super) shrink: bool,
}

/// The rounds of [`relieve_worst`] with the given moves.
pub(super) fn relief_rounds(
    problem: &CoverProblem<'_>,
    req: &Requirement,
    cover: &mut Cover,
    objective: CoverObjective,
    moves: ReliefMoves,
    scratch: &mut ReliefScratch,
) {
    let mix = matches!(objective, CoverObjective::Mix(_));
    let n = problem.nodes();
    let mut stuck = vec![false; n];
    // the round's changes, to take back (mixed objective)
    let mut undo: Vec<Undo> = Vec::new();
    loop {
        let start_max = worst(cover);
        let saved = mix.then(|| objective_value(cover, objective));
        undo.clear();
        // one round: until the maximum drops or every agent at it is stuck
        let dropped = loop {
            let dmax = worst(cover);
            if dmax < start_max {
                break true;
            }
            let Some(w) = (0..n).find(|&v| cover.d(v) == dmax && !stuck[v]) else {
                break false;
            };
            let log = if mix { Some(&mut undo) } else { None };
            if relief_step(problem, req, cover, w, dmax, moves, scratch, log) {
                stuck.iter_mut().for_each(|s| *s = false);
            } else {
                stuck[w] = true;
            }
        };
        if let Some(value) = saved {
            if !dropped || objective_value(cover, objective) >= value - 1e-9 {
                while let Some(change) = undo.pop() {
                    match change {
                        Undo::Pushed => cover.pop_set(),
                        Undo::Replaced(p, old) => cover.replace_set(p as usize, old),
                    }
                }
                return;
            }
        }
        if !dropped {
            return;
        }
    }
}

/// A change [`relief_step`] made, as it can be taken back.
pub(super) enum Undo {
    /// a set was appended
    Pushed,
    /// set `p` held these nodes
    Replaced(u32, Vec<u32>),
}

/// Scratch of [`relief_step`] (kept across steps: no allocation per step).
pub(super) struct ReliefScratch {
    pub(super) steiner: SteinerScratch,
    pub(super) rebuild: RebuildScratch,
    /// the candidate at hand and the best so far
    pub(super) candidate: FlatSets,
    pub(super) best: FlatSets,
    pub(super) counts: SetCounts,
    /// the nodes of every set changed so far
    pub(super) touched: Vec<bool>,
}

/// One change of [`relieve_worst`] at the worst agent `w` (dimension
/// `dmax`): the cheapest rebuild that lowers `D(P_w)` and lifts no agent to
/// `dmax`, or else (`allow_merges`) the best merge at `w`. Whether one was
/// applied; `log` (if given) gets what it changed.
#[allow(clippy::too_many_arguments)]
pub(super) fn relief_step(
    problem: &CoverProblem<'_>,
    req: &Requirement,
    cover: &mut Cover,
    w: usize,
    dmax: usize,
    moves: ReliefMoves,
    scratch: &mut ReliefScratch,
    mut log: Option<&mut Vec<Undo>>,
) -> bool {
    let comm = problem.communication();
    // (added states, set to replace); its replacement is `scratch.best`
    let mut best: Option<(i64, u32)> = None;
    for k in 0..cover.memberships(w).len() {
        let p = cover.memberships(w)[k];
        let len = cover.set(p as usize).len();
        scratch.rebuild.prepare(req, cover, p);
        for x in 0..len {
            let u = cover.set(p as usize)[x];
            if !moves.shrink && u != w as u32 {
                continue;
            }
            // a rebuild wins only below the best so far: its squared set
            // sizes must stay under this
            let limit = best.map_or(i64::MAX, |(b, _)| (len * len) as i64 + b - 1);
            let new_sets = &mut scratch.candidate;
            if !rebuild_avoiding(
                comm,
                cover,
                p,
                u,
                dmax,
                limit,
                (&mut scratch.steiner, &mut scratch.rebuild),
                new_sets,
            ) {
                continue;
            }
            // the rebuild keeps every agent below dmax, w (a node of S)
            // among them: w gains
            let added = new_sets.squares() - (len * len) as i64;
            if best.is_none_or(|(b, _)| added < b) {
                best = Some((added, p));
                std::mem::swap(&mut scratch.candidate, &mut scratch.best);
            }
        }
    }
    if let Some((_, p)) = best {
        if let Some(log) = log.as_deref_mut() {
            log.push(Undo::Replaced(p, cover.set(p as usize).to_vec()));
            log.extend(scratch.best.iter().map(|_| Undo::Pushed));
        }
        for &v in cover.set(p as usize) {
            scratch.touched[v as usize] = true;
        }
        cover.replace_set(p as usize, Vec::new());
        for s in scratch.best.iter() {
            for &v in s {
                scratch.touched[v as usize] = true;
            }
            cover.push_set(s.to_vec());
        }
        return true;
    }
    if moves.merges {
        if let Some(m) = merge_at_worst(cover, w, dmax, &mut scratch.counts) {
            if let Some(log) = log {
                for &q in &m.inside {
                    log.push(Undo::Replaced(q, cover.set(q as usize).to_vec()));
                }
            }
            for &v in &m.union {
                scratch.touched[v as usize] = true;
            }
            apply_union(cover, m.union, &m.inside, m.inside[0]);
            return true;
        }
    }
    false
}

/// The pairs `(a, b)`, `a < b`, of the requirement that set `p` alone
/// covers, into `out`.
pub(super) fn unique_pairs(req: &Requirement, cover: &Cover, p: u32, out: &mut Vec<(u32, u32)>) {
    out.clear();
    let set = cover.set(p as usize);
    for &a in set {
        for &b in req.row(a) {
            if b > a
                && set.binary_search(&b).is_ok()
                && cover.shared_sets(a as usize, b as usize) == 1
            {
                out.push((a, b));
            }
        }
    }
}
