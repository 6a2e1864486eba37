//! Merging: the objective, the caps, the greedy merge phase and the merge
//! at the worst agent, with their set-counting scratch.

use super::*;

/// The objective's value of `cover` for `n = 1` (no messages counted).
pub(super) fn objective_value(cover: &Cover, objective: CoverObjective) -> f64 {
    CoverCost::in_nodes(cover).value(objective, cover.nodes())
}

/// Which merges a cap on `D(P_i)` allows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Cap {
    /// Every merge.
    None,
    /// A merge that raises no agent's `D` to above the cap (one that lowers
    /// the `D` of an agent already above it is allowed).
    Lift(usize),
    /// A merge after which every member of the union is within the cap.
    Hard(usize),
}

impl Cap {
    /// Whether a merge whose members `union` end at `after(v)` (now
    /// `now(v)`) is allowed.
    pub(super) fn allows(
        self,
        after: impl Fn(u32) -> usize,
        now: impl Fn(u32) -> usize,
        union: &[u32],
    ) -> bool {
        match self {
            Cap::None => true,
            Cap::Lift(c) => union.iter().all(|&v| {
                let d = after(v);
                d <= c || d <= now(v)
            }),
            Cap::Hard(c) => union.iter().all(|&v| after(v) <= c),
        }
    }
}

/// Greedy merging by objective decrease, in passes over the nodes: at node
/// `i`, the best merge of two sets of `P_i` is applied while one pays;
/// passes repeat until one applies nothing (each merge lowers the
/// objective, so this ends). `cap` restricts the candidates (see [`Cap`]).
/// `since`: the cover has changed only at the nodes it marks since a merge
/// phase with these settings and no cap ended (no merge paid then): only
/// the nodes with a set holding a marked node are examined at first.
/// The nodes of every merged union are marked in the result.
pub(super) fn merge_phase(
    cover: &mut Cover,
    s: &PairMergeSettings,
    cap: Cap,
    since: Option<&[bool]>,
    info: &mut SolveInfo,
) -> Vec<bool> {
    let nodes = cover.nodes();
    let mut union = Vec::new();
    let (mut counts, mut inside) = (SetCounts::default(), Vec::new());
    let mut ps: Vec<u32> = Vec::new();
    // a node is re-examined only if a merge touched a set it shares with the
    // merged union: otherwise its candidates are unchanged and none pays
    let mut dirty = match since {
        None => vec![true; nodes],
        Some(changed) => {
            let mut dirty = vec![false; nodes];
            for set in cover.sets() {
                if set.iter().any(|&v| changed[v as usize]) {
                    for &w in set {
                        dirty[w as usize] = true;
                    }
                }
            }
            dirty
        }
    };
    let mut touched = vec![false; nodes];
    let by_total = matches!(
        s.objective,
        CoverObjective::Total | CoverObjective::Budget(_)
    );
    loop {
        let mut changed = false;
        for i in 0..nodes {
            if !dirty[i] {
                continue;
            }
            loop {
                ps.clear();
                ps.extend_from_slice(cover.memberships(i));
                let mut best: Option<(f64, u32, u32)> = None;
                for (x, &a) in ps.iter().enumerate() {
                    for &b in &ps[x + 1..] {
                        let (sa, sb) = (cover.set(a as usize), cover.set(b as usize));
                        if sa.len() + sb.len() > s.max_set.saturating_add(1) {
                            continue;
                        }
                        let delta = if by_total {
                            // the change of the total needs neither the union
                            // nor the list of sets inside it: those only for
                            // a merge that pays
                            let (size, delta) = total_delta(cover, sa, sb, &mut counts);
                            if size > s.max_set
                                || !(delta < -1e-9 && best.is_none_or(|(d, _, _)| delta < d))
                            {
                                continue;
                            }
                            if cap != Cap::None {
                                union_into(sa, sb, &mut union);
                                sets_inside_into(cover, &union, &mut counts, &mut inside);
                            }
                            delta
                        } else {
                            union_into(sa, sb, &mut union);
                            if union.len() > s.max_set {
                                continue;
                            }
                            merge_delta(cover, &union, s.objective, (&mut counts, &mut inside))
                        };
                        if delta < -1e-9
                            && best.is_none_or(|(d, _, _)| delta < d)
                            && cap.allows(
                                |v| d_after_union(cover, v, union.len(), &inside),
                                |v| cover.d(v as usize),
                                &union,
                            )
                        {
                            best = Some((delta, a, b));
                        }
                    }
                }
                let Some((_, a, b)) = best else {
                    dirty[i] = false;
                    break;
                };
                union_into(cover.set(a as usize), cover.set(b as usize), &mut union);
                let size = union.len();
                sets_inside_into(cover, &union, &mut counts, &mut inside);
                for &v in &union {
                    touched[v as usize] = true;
                }
                apply_union(cover, union.clone(), &inside, a);
                for &v in cover.set(a as usize) {
                    for &q in cover.memberships(v as usize) {
                        for &w in cover.set(q as usize) {
                            dirty[w as usize] = true;
                        }
                    }
                }
                info.merges.push(crate::MergeRecord {
                    node: i as u32,
                    subset: vec![a, b],
                    into: a,
                    size,
                });
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    touched
}

/// Scratch of [`sets_inside_into`] and [`total_delta`]; keep one per
/// solve (no allocation once grown to the number of sets).
#[derive(Default)]
pub(super) struct SetCounts {
    /// [`sets_inside_into`]: a count per set id (all zero between uses)
    /// and the ids counted
    pub(super) count: Vec<u32>,
    pub(super) touched: Vec<u32>,
    /// [`total_delta`]: a count per set id, current where its stamp is
    /// the generation at hand (no reset between uses)
    pub(super) by_stamp: Vec<u32>,
    pub(super) stamp: Vec<u32>,
    pub(super) generation: u32,
}

impl SetCounts {
    /// A new generation for `sets` set ids (every count stale).
    pub(super) fn next_generation(&mut self, sets: usize) -> u32 {
        if self.by_stamp.len() < sets {
            self.by_stamp.resize(sets, 0);
            self.stamp.resize(sets, 0);
        }
        // generations run 1, 2, ...; stamps start at 0 and go back to it
        // when the generations wrap
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.stamp.iter_mut().for_each(|s| *s = 0);
            self.generation = 1;
        }
        self.generation
    }
}

/// The ids (ascending) of the non-empty sets contained in the sorted node
/// set `u`, into `out`: counting, over the nodes of `u`, the sets that hold
/// them, a set is counted `|q ∩ u|` times, so it lies inside `u` exactly
/// when that count is its size. `counts` is scratch (no allocation once it
/// has grown: keep one per solve, its size is the number of sets).
pub(super) fn sets_inside_into(
    cover: &Cover,
    u: &[u32],
    counts: &mut SetCounts,
    out: &mut Vec<u32>,
) {
    let SetCounts { count, touched, .. } = counts;
    if count.len() < cover.sets().len() {
        count.resize(cover.sets().len(), 0);
    }
    touched.clear();
    for &v in u {
        for &q in cover.memberships(v as usize) {
            let c = &mut count[q as usize];
            if *c == 0 {
                touched.push(q);
            }
            *c += 1;
        }
    }
    out.clear();
    for &q in touched.iter() {
        if count[q as usize] as usize == cover.set(q as usize).len() {
            out.push(q);
        }
        count[q as usize] = 0;
    }
    out.sort_unstable();
}

/// The union of the sorted, distinct `a` and `b` into `out` (sorted,
/// distinct).
pub(super) fn union_into(a: &[u32], b: &[u32], out: &mut Vec<u32>) {
    out.clear();
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Less => {
                out.push(a[i]);
                i += 1;
            }
            std::cmp::Ordering::Greater => {
                out.push(b[j]);
                j += 1;
            }
            std::cmp::Ordering::Equal => {
                out.push(a[i]);
                i += 1;
                j += 1;
            }
        }
    }
    out.extend_from_slice(&a[i..]);
    out.extend_from_slice(&b[j..]);
}

/// For the merge of the sets `a` and `b` (sorted, distinct), the size of
/// their union `U` and the change of the total, `|U|^2 - sum_{S ⊆ U}
/// |S|^2` (as [`merge_delta`] by the total), without making `U`: the sets
/// holding nodes of `U` are counted over `a` and then the nodes of `b` not
/// in `a`, in a new generation of `counts` (scratch).
pub(super) fn total_delta(
    cover: &Cover,
    a: &[u32],
    b: &[u32],
    counts: &mut SetCounts,
) -> (usize, f64) {
    let g = counts.next_generation(cover.sets().len());
    let SetCounts {
        by_stamp: count,
        stamp,
        ..
    } = counts;
    let mut removed = 0usize;
    // a set is inside U when its count reaches its size (each node of U
    // counts once)
    let mut add = |v: u32| {
        for &q in cover.memberships(v as usize) {
            let q = q as usize;
            if stamp[q] != g {
                stamp[q] = g;
                count[q] = 0;
            }
            count[q] += 1;
            let len = cover.set(q).len();
            if count[q] as usize == len {
                removed += len * len;
            }
        }
    };
    let mut size = a.len();
    for &v in a {
        add(v);
    }
    let mut i = 0;
    for &v in b {
        while i < a.len() && a[i] < v {
            i += 1;
        }
        if i == a.len() || a[i] != v {
            add(v);
            size += 1;
        }
    }
    (size, (size * size) as f64 - removed as f64)
}

/// `D(P_v)` after the sets `inside` (ascending ids) are replaced by one
/// set of `u_len` nodes that contains `v`.
pub(super) fn d_after_union(cover: &Cover, v: u32, u_len: usize, inside: &[u32]) -> usize {
    let removed: usize = cover
        .memberships(v as usize)
        .iter()
        .filter(|q| inside.binary_search(q).is_ok())
        .map(|&q| cover.set(q as usize).len())
        .sum();
    cover.d(v as usize) + u_len - removed
}

/// Replaces the sets `inside` (ascending ids, among them `keep`) by `u`,
/// which takes the id `keep`.
pub(super) fn apply_union(cover: &mut Cover, u: Vec<u32>, inside: &[u32], keep: u32) {
    for &q in inside {
        if q != keep {
            cover.replace_set(q as usize, Vec::new());
        }
    }
    cover.replace_set(keep as usize, u);
}

/// Change of the objective if `u` replaces every set contained in it
/// (`counts`, `inside`: scratch).
pub(super) fn merge_delta(
    cover: &Cover,
    u: &[u32],
    objective: CoverObjective,
    (counts, inside): (&mut SetCounts, &mut Vec<u32>),
) -> f64 {
    sets_inside_into(cover, u, counts, inside);
    let removed: f64 = inside
        .iter()
        .map(|&q| {
            let s = cover.set(q as usize).len();
            (s * s) as f64
        })
        .sum();
    let total_delta = (u.len() * u.len()) as f64 - removed;
    match objective {
        // the budget's merges are by the total, under a cap
        CoverObjective::Total | CoverObjective::Budget(_) => total_delta,
        CoverObjective::Max | CoverObjective::Mix(_) => {
            // new D of the members of U; others unchanged
            let new_max_u = u
                .iter()
                .map(|&v| d_after_union(cover, v, u.len(), inside))
                .max()
                .unwrap_or(0);
            let old_max_u = u.iter().map(|&v| cover.d(v as usize)).max().unwrap_or(0);
            let max_delta = new_max_u as f64 - old_max_u as f64;
            match objective {
                CoverObjective::Max => max_delta + 1e-6 * total_delta,
                CoverObjective::Mix(w) => {
                    w * total_delta / cover.nodes().max(1) as f64 + (1.0 - w) * max_delta
                }
                CoverObjective::Total | CoverObjective::Budget(_) => {
                    unreachable!("handled above")
                }
            }
        }
    }
}

/// At the worst agent `w` (dimension `dmax`), the merge of two of its
/// sets (deleting every set inside the union) that lowers `D(P_w)` most
/// while keeping every agent below `dmax`: the union and the sets inside it
/// (ascending).
pub(super) fn merge_at_worst(
    cover: &Cover,
    w: usize,
    dmax: usize,
    counts: &mut SetCounts,
) -> Option<WorstMerge> {
    let ps = cover.memberships(w);
    let (mut u, mut inside) = (Vec::new(), Vec::new());
    let mut best: Option<(usize, u32, u32)> = None;
    for (x, &a) in ps.iter().enumerate() {
        for &b in &ps[x + 1..] {
            union_into(cover.set(a as usize), cover.set(b as usize), &mut u);
            sets_inside_into(cover, &u, counts, &mut inside);
            let dw = d_after_union(cover, w as u32, u.len(), &inside);
            if dw < dmax
                && u.iter()
                    .all(|&v| d_after_union(cover, v, u.len(), &inside) < dmax)
                && best.as_ref().is_none_or(|(b, _, _)| dw < *b)
            {
                best = Some((dw, a, b));
            }
        }
    }
    let (_, a, b) = best?;
    union_into(cover.set(a as usize), cover.set(b as usize), &mut u);
    sets_inside_into(cover, &u, counts, &mut inside);
    Some(WorstMerge { union: u, inside })
}

/// A merge found by [`merge_at_worst`].
pub(super) struct WorstMerge {
    pub(super) union: Vec<u32>,
    pub(super) inside: Vec<u32>,
}
