//! A cover strategy that beats the paper's greedy: one small set per
//! physical requirement, then merges that pay off, then Pareto pruning.

use cover_graph::{path_union, BfsScratch};

use crate::check::prune_near;
use crate::{
    prune, Cover, CoverCost, CoverError, CoverObjective, CoverProblem, CoverSolution,
    CoverStrategy, SolveInfo,
};

/// Settings of [`PairMerge`].
#[derive(Debug, Clone, PartialEq)]
pub struct PairMergeSettings {
    /// What the merges minimise (default: total observer states).
    pub objective: CoverObjective,
    /// Largest set the merge phase may create (default: no limit; the
    /// objective alone decides).
    pub max_set: usize,
}

impl Default for PairMergeSettings {
    fn default() -> Self {
        PairMergeSettings {
            objective: CoverObjective::Total,
            max_set: usize::MAX,
        }
    }
}

/// **Pair-merge**: the requirement of MODEL.md §2 is symmetric in a pair
/// — `j ∈ N_i` needs one connected set containing both `i` and `j`, which
/// also serves `i ∈ N_j` — so the strategy
///
/// 1. covers every physical pair `{i, j}` not yet covered by a set of its
///    own: the BFS path `Pa(i, j)` of the communication network (an edge
///    when the two can talk directly), pairs in ascending order; nodes with
///    no requirement get a singleton;
/// 2. merges, node by node in passes, the two sets of `P_i` whose union
///    `U` (and the deletion of every set contained in `U`) lowers the
///    objective most — for the total `sum_p |O_p|^2` this is
///    `|U|^2 - sum_{S ⊆ U} |S|^2 < 0`, e.g. three edges of a triangle
///    become one set — until a pass applies nothing;
/// 3. applies the Pareto moves ([`prune`]);
/// 4. relieves the worst agent `w` while it can: of the sets `S ∋ w` and
///    the nodes `u ∈ S`, the rebuild of `S` without `u` that adds the
///    fewest states — the pairs only `S` covers, those not at `u` grouped by
///    shared nodes, each group in a connected set that avoids `u`, each
///    pair at `u` in a shortest-path set of its own; `u = w` takes `w` out
///    of `S`, another `u` shrinks a set of `w` — or (for the worst-agent
///    and mixed objectives) two sets of `P_w` are merged, whenever `D(P_w)`
///    drops and no agent reaches the old maximum. For the mixed objective
///    the changes go in rounds, each until the maximum drops, and a round
///    is kept only if it lowers the objective. Then prunes again. For the
///    total this step (with `u = w` only) is kept only if, pruned, it does
///    not raise the total.
///
/// For the worst-agent objective, steps 2–4 run from three starts (merging
/// by the total, merging by the worst agent, no merging), and the runs that
/// reach the lowest worst agent end with the merges of step 2 by the total
/// that lift no agent above it, and a prune; the mixed objective runs once
/// (merging by the total) and ends the same way. For a budget
/// ([`CoverObjective::Budget`]) the candidates are the total's and the
/// worst agent's covers and five starts whose phase-1 paths avoid the
/// agents they would lift over a routing budget near the given one; each
/// candidate within the budget then takes the merges that keep it there,
/// and the one with the lowest total wins (none within it: the lowest
/// worst agent).
///
/// Measured on the shipped grids from case118 up (`docs/cover-quality.md`):
/// with the total objective 22–25 % fewer observer states than the paper's
/// cover; with `Mix(0.8)` one cover both 20–25 % below the paper's total
/// and 31–50 % below its worst agent (case118 1652 / 44 against 2082 / 64);
/// with the worst-agent objective a worst agent 34–50 % below the paper's;
/// a budget of 70 % of the paper's worst agent is kept on all three. Run
/// times against the paper's solver are in the same document.
///
/// Small sets are what the quadratic cost rewards: a set of `s` nodes costs
/// `s^2` states, paid by each of its members. Deterministic (no
/// randomness); always valid (every pair is covered by a connected set).
///
/// # Complexity
/// One early-stopping BFS per uncovered pair; a merge pass examines the
/// pairs of sets sharing a node (`sum_i |P_i|^2` candidates, each costing
/// about the sizes of the sets involved); each relief step rebuilds the
/// sets of one agent by early-stopping BFS.
#[derive(Debug, Clone, Default)]
pub struct PairMerge {
    /// The settings.
    pub settings: PairMergeSettings,
}

impl CoverStrategy for PairMerge {
    fn name(&self) -> &str {
        "pair-merge"
    }

    fn solve(&self, problem: &CoverProblem<'_>) -> Result<CoverSolution, CoverError> {
        let comm = problem.communication();
        let n = problem.nodes();
        let mut info = SolveInfo::new(self.name());
        let mut cover = Cover::empty(n);
        let mut scratch = BfsScratch::new(n);
        let mut path = Vec::new();
        let pairs = problem.requirement_pairs();
        for &(i, j) in &pairs {
            if cover.shared_sets(i as usize, j as usize) > 0 {
                continue;
            }
            path_union(comm, i, &[j], &mut scratch, &mut path);
            cover.push_set(path.clone());
        }
        let req = requirement_adjacency(n, &pairs);
        for i in 0..n {
            if cover.memberships(i).is_empty() {
                cover.push_set(vec![i as u32]);
                info.singletons_added += 1;
            }
        }
        info.phase1_sets = Some(cover.sets().to_vec());
        let (cover, merges) = match self.settings.objective {
            CoverObjective::Budget(cap) => self.within_budget(problem, &req, &cover, cap),
            obj => self.pipeline(problem, &req, cover, obj),
        };
        info.merges = merges;
        Ok(CoverSolution { cover, info })
    }
}

impl PairMerge {
    /// Pair-merge minimising `objective`, every other setting at its
    /// default.
    ///
    /// # Example
    /// ```
    /// use cover_solver::{CoverObjective, PairMerge};
    /// let s = PairMerge::with_objective(CoverObjective::Max);
    /// assert_eq!(s.settings.objective, CoverObjective::Max);
    /// ```
    pub fn with_objective(objective: CoverObjective) -> Self {
        PairMerge {
            settings: PairMergeSettings {
                objective,
                ..Default::default()
            },
        }
    }

    /// Steps 2–4 from the phase-1 cover for `obj` (not the budget): every
    /// start, the capped merges of the worst-agent objective, the best by
    /// the objective (ties: the lower total). Every run ends pruned.
    fn pipeline(
        &self,
        problem: &CoverProblem<'_>,
        req: &Requirement,
        cover: Cover,
        obj: CoverObjective,
    ) -> (Cover, Vec<crate::MergeRecord>) {
        let value = |c: &Cover| (objective_value(c, obj), c.total());
        // (merge criterion or none, whether the worst-agent step may merge)
        let runs: &[(Option<CoverObjective>, bool)] = match obj {
            CoverObjective::Total | CoverObjective::Budget(_) => {
                &[(Some(CoverObjective::Total), false)]
            }
            // merging by the mixed objective never won on the grids or the
            // random networks measured: two starts
            // merging by the mixed objective, or not merging, never won on
            // the grids once the relief shrinks sets: one start
            CoverObjective::Mix(_) => &[(Some(CoverObjective::Total), true)],
            CoverObjective::Max => &[
                (Some(CoverObjective::Total), true),
                (Some(obj), true),
                (None, true),
            ],
        };
        // (cover, merges, and for a run merged by the total: the nodes of
        // every set changed since its merge phase, after which no merge by
        // the total paid anywhere)
        type Run = (Cover, Vec<crate::MergeRecord>, Option<Vec<bool>>);
        let mut done: Vec<Run> = Vec::new();
        // every run but the last on a copy
        let mut start = Some(cover);
        for (k, &(merge, relieve_merges)) in runs.iter().enumerate() {
            let mut c = if k + 1 == runs.len() {
                start.take().expect("the start cover")
            } else {
                start.clone().expect("the start cover")
            };
            let mut run_info = SolveInfo::new(self.name());
            if let Some(m) = merge {
                let ms = PairMergeSettings {
                    objective: m,
                    ..self.settings.clone()
                };
                merge_phase(&mut c, &ms, Cap::None, None, &mut run_info);
                c.compact();
            }
            let mut since = vec![false; c.nodes()];
            prune_near(problem, &mut c, None, Some(&mut since));
            // for the total, the worst-agent step (whose rebuilds may pay
            // for each other once pruned) is kept only if it costs nothing
            let before = (obj == CoverObjective::Total).then(|| c.clone());
            let touched = relieve_worst(problem, req, &mut c, relieve_merges, obj);
            c.compact();
            prune_near(problem, &mut c, Some(&touched), Some(&mut since));
            if let Some(before) = before {
                if value(&c).1 > value(&before).1 {
                    c = before;
                }
            }
            for (s, t) in since.iter_mut().zip(&touched) {
                *s |= t;
            }
            let merged_by_total = merge == Some(CoverObjective::Total);
            done.push((c, run_info.merges, merged_by_total.then_some(since)));
        }
        if matches!(obj, CoverObjective::Mix(_)) {
            for (c, _, since) in done.iter_mut() {
                let cap = worst(c);
                self.capped_merges(problem, c, Cap::Lift(cap), since.as_deref());
            }
        }
        if obj == CoverObjective::Max {
            // the worst agent is settled: for the runs that reach the lowest,
            // merges that lower the total without lifting any agent above it
            // are free
            let cap = done.iter().map(|(c, _, _)| worst(c)).min().unwrap_or(0);
            for (c, _, since) in done.iter_mut().filter(|(c, _, _)| worst(c) == cap) {
                self.capped_merges(problem, c, Cap::Lift(cap), since.as_deref());
            }
        }
        let mut best: Option<((f64, usize), Cover, Vec<crate::MergeRecord>)> = None;
        for (c, merges, _) in done {
            let v = value(&c);
            if best
                .as_ref()
                .is_none_or(|(b, _, _)| v.0 < b.0 - 1e-9 || (v.0 <= b.0 + 1e-9 && v.1 < b.1))
            {
                best = Some((v, c, merges));
            }
        }
        let (_, cover, merges) = best.expect("at least one run");
        (cover, merges)
    }

    /// The merges of step 2 by the total that `cap` allows, then a prune,
    /// on a pruned cover. `since`: the cover has changed only at the nodes
    /// it marks since a merge phase by the total after which no merge paid
    /// (so only merges near them can pay now).
    fn capped_merges(
        &self,
        problem: &CoverProblem<'_>,
        cover: &mut Cover,
        cap: Cap,
        since: Option<&[bool]>,
    ) {
        let ms = PairMergeSettings {
            objective: CoverObjective::Total,
            ..self.settings.clone()
        };
        let touched = merge_phase(cover, &ms, cap, since, &mut SolveInfo::new(self.name()));
        cover.compact();
        // only the merges' surroundings can have changed
        prune_near(problem, cover, Some(&touched), None);
    }

    /// The fewest total states with every `D(P_i) <= cap`: candidates from
    /// the total's pipeline, the worst agent's pipeline and five
    /// budget-aware starts (phase-1 paths routed around agents the path
    /// would lift above a routing budget from `cap - 1` to `cap + 2`, then
    /// capped merges, and the worst agent relieved as far as it goes when
    /// it is over `cap`);
    /// every candidate within the budget then takes the merges that keep
    /// it there. The feasible candidate with the lowest total wins; if
    /// none is within the budget, the one with the lowest worst agent.
    fn within_budget(
        &self,
        problem: &CoverProblem<'_>,
        req: &Requirement,
        phase1: &Cover,
        cap: usize,
    ) -> (Cover, Vec<crate::MergeRecord>) {
        // (cover, merges, whether its last merge pass ran at `cap`: on a
        // cover within the budget another pass there would find nothing)
        let (total, merges) = self.pipeline(problem, req, phase1.clone(), CoverObjective::Total);
        let (max, max_merges) = self.pipeline(problem, req, phase1.clone(), CoverObjective::Max);
        // the worst-agent pipeline ends with merges capped at its own worst
        let max_settled = worst(&max) == cap;
        let mut cands = vec![(total, merges, false), (max, max_merges, max_settled)];
        // the budget-aware start, routed for budgets from one tighter to two
        // looser (the worst agent relieved down to the budget after) and
        // with either cap rule for the budget itself: no single choice wins
        // everywhere (case118 at 44 states: routed for 48, 1708 states;
        // routed for 44, 1748)
        let tighter = cap.saturating_sub(1);
        for (route, rule) in [
            (tighter, Cap::Hard(tighter)),
            (cap, Cap::Hard(cap)),
            (cap, Cap::Lift(cap)),
            (cap + 1, Cap::Lift(cap + 1)),
            (cap + 2, Cap::Lift(cap + 2)),
        ] {
            let mut routed = budget_phase1(problem, route);
            prune(problem, &mut routed);
            self.capped_merges(problem, &mut routed, rule, None);
            let mut settled = route == cap;
            if worst(&routed) > cap {
                let touched = relieve_worst(problem, req, &mut routed, true, CoverObjective::Max);
                routed.compact();
                prune_near(problem, &mut routed, Some(&touched), None);
                let reached = worst(&routed).max(cap);
                self.capped_merges(problem, &mut routed, Cap::Lift(reached), None);
                settled = reached == cap;
            }
            cands.push((routed, Vec::new(), settled));
        }
        for (c, _, _) in cands
            .iter_mut()
            .filter(|(c, _, settled)| !settled && worst(c) <= cap)
        {
            self.capped_merges(problem, c, Cap::Lift(cap), None);
        }
        // feasible first, then the lower total (over budget: the lower worst
        // agent), then the lower worst agent
        let key = |c: &Cover| {
            let w = worst(c);
            if w <= cap {
                (0, c.total(), w)
            } else {
                (1, w, c.total())
            }
        };
        let (cover, merges, _) = cands
            .into_iter()
            .min_by_key(|(c, _, _)| key(c))
            .expect("seven candidates");
        (cover, merges)
    }
}

/// The largest `D(P_i)`.
fn worst(cover: &Cover) -> usize {
    cover.d_all().iter().copied().max().unwrap_or(0)
}

/// Phase 1 for a budget: each uncovered pair's shortest path, or, if that
/// would lift an agent above `cap`, the shortest path whose interior avoids
/// the agents it would lift (re-tried with the longer path's length, up to
/// three times; the plain shortest path if none fits); singletons for nodes
/// without a requirement.
fn budget_phase1(problem: &CoverProblem<'_>, cap: usize) -> Cover {
    let comm = problem.communication();
    let n = problem.nodes();
    let mut cover = Cover::empty(n);
    let mut scratch = BfsScratch::new(n);
    let mut path = Vec::new();
    let (mut mark, mut parent, mut stamp) = (vec![0u32; n], vec![u32::MAX; n], 0u32);
    let over = |p: &[u32], c: &Cover| p.iter().any(|&v| c.d(v as usize) + p.len() > cap);
    for (i, j) in problem.requirement_pairs() {
        if cover.shared_sets(i as usize, j as usize) > 0 {
            continue;
        }
        path_union(comm, i, &[j], &mut scratch, &mut path);
        if over(&path, &cover) {
            let mut len = path.len();
            for _ in 0..3 {
                let c = &cover;
                let Some(q) = path_avoiding(
                    comm,
                    i,
                    j,
                    |v| c.d(v as usize) + len > cap,
                    (&mut mark, &mut parent, &mut stamp),
                ) else {
                    break;
                };
                if !over(&q, &cover) {
                    path = q;
                    break;
                }
                if q.len() <= len {
                    break;
                }
                len = q.len();
            }
        }
        cover.push_set(path.clone());
    }
    for i in 0..n {
        if cover.memberships(i).is_empty() {
            cover.push_set(vec![i as u32]);
        }
    }
    cover
}

/// The shortest communication path from `a` to `b` (sorted nodes) whose
/// interior avoids the nodes `blocked` rejects; `None` if there is none.
fn path_avoiding(
    comm: &cover_graph::CommNetwork,
    a: u32,
    b: u32,
    blocked: impl Fn(u32) -> bool,
    (mark, parent, stamp): (&mut [u32], &mut [u32], &mut u32),
) -> Option<Vec<u32>> {
    *stamp += 1;
    let g = *stamp;
    let mut queue = vec![a];
    mark[a as usize] = g;
    let mut head = 0;
    while head < queue.len() {
        let u = queue[head];
        head += 1;
        for &v in comm.neighbors(u as usize) {
            if mark[v as usize] == g {
                continue;
            }
            if v == b {
                let mut path = vec![b, u];
                let mut x = u;
                while x != a {
                    x = parent[x as usize];
                    path.push(x);
                }
                path.sort_unstable();
                path.dedup();
                return Some(path);
            }
            if blocked(v) {
                continue;
            }
            mark[v as usize] = g;
            parent[v as usize] = u;
            queue.push(v);
        }
    }
    None
}

/// The objective's value of `cover` for `n = 1` (no messages counted).
fn objective_value(cover: &Cover, objective: CoverObjective) -> f64 {
    CoverCost::in_nodes(cover).value(objective, cover.nodes())
}

/// Which merges a cap on `D(P_i)` allows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Cap {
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
    fn allows(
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
fn merge_phase(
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
struct SetCounts {
    /// [`sets_inside_into`]: a count per set id (all zero between uses)
    /// and the ids counted
    count: Vec<u32>,
    touched: Vec<u32>,
    /// [`total_delta`]: a count per set id, current where its stamp is
    /// the generation at hand (no reset between uses)
    by_stamp: Vec<u32>,
    stamp: Vec<u32>,
    generation: u32,
}

impl SetCounts {
    /// A new generation for `sets` set ids (every count stale).
    fn next_generation(&mut self, sets: usize) -> u32 {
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
fn sets_inside_into(cover: &Cover, u: &[u32], counts: &mut SetCounts, out: &mut Vec<u32>) {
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
fn union_into(a: &[u32], b: &[u32], out: &mut Vec<u32>) {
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
fn total_delta(cover: &Cover, a: &[u32], b: &[u32], counts: &mut SetCounts) -> (usize, f64) {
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
fn d_after_union(cover: &Cover, v: u32, u_len: usize, inside: &[u32]) -> usize {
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
fn apply_union(cover: &mut Cover, u: Vec<u32>, inside: &[u32], keep: u32) {
    for &q in inside {
        if q != keep {
            cover.replace_set(q as usize, Vec::new());
        }
    }
    cover.replace_set(keep as usize, u);
}

/// Change of the objective if `u` replaces every set contained in it
/// (`counts`, `inside`: scratch).
fn merge_delta(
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
fn merge_at_worst(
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
struct WorstMerge {
    union: Vec<u32>,
    inside: Vec<u32>,
}

/// Undirected requirement adjacency: `b` in `row(a)` when `a ∈ N_b` or
/// `b ∈ N_a` (rows sorted), stored flat.
struct Requirement {
    start: Vec<usize>,
    adj: Vec<u32>,
}

impl Requirement {
    fn row(&self, a: u32) -> &[u32] {
        &self.adj[self.start[a as usize]..self.start[a as usize + 1]]
    }
}

fn requirement_adjacency(nodes: usize, pairs: &[(u32, u32)]) -> Requirement {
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
struct SteinerScratch {
    mark: Vec<u32>,
    parent: Vec<u32>,
    stamp: u32,
    in_tree: Vec<u32>,
    tree_stamp: u32,
    /// the terminals of the current search (stamped like `in_tree`)
    terminal: Vec<u32>,
    queue: Vec<(u32, usize)>,
}

impl SteinerScratch {
    fn new(nodes: usize) -> Self {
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
struct FlatSets {
    nodes: Vec<u32>,
    /// where each set ends in `nodes`
    ends: Vec<usize>,
}

impl FlatSets {
    fn clear(&mut self) {
        self.nodes.clear();
        self.ends.clear();
    }

    fn iter(&self) -> impl Iterator<Item = &[u32]> {
        let starts = std::iter::once(0).chain(self.ends.iter().copied());
        starts.zip(&self.ends).map(|(a, &b)| &self.nodes[a..b])
    }

    fn push(&mut self, set: &[u32]) {
        self.nodes.extend_from_slice(set);
        self.ends.push(self.nodes.len());
    }

    /// The set pushed last (empty if none).
    fn last(&self) -> &[u32] {
        let end = self.ends.last().copied().unwrap_or(0);
        let start = self.ends.len().checked_sub(2).map_or(0, |k| self.ends[k]);
        &self.nodes[start..end]
    }

    /// The sum of the squared set sizes.
    fn squares(&self) -> i64 {
        self.iter().map(|s| (s.len() * s.len()) as i64).sum()
    }
}

/// A connected set containing `terminals` (sorted, non-empty) and not
/// `avoid`, of at most `max_size` nodes, appended (sorted) to `out`: grown
/// from the first terminal by shortest communication paths to the nearest
/// terminal not yet reached. Its size, or `None` (and `out` unchanged) if
/// `avoid` separates them or the set would exceed `max_size` (the search
/// never looks farther than that).
fn steiner_avoiding(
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
fn relieve_worst(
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
struct ReliefMoves {
    /// merge two sets of the worst agent when no rebuild helps
    merges: bool,
    /// rebuild a set of the worst agent without another of its nodes
    shrink: bool,
}

/// The rounds of [`relieve_worst`] with the given moves.
fn relief_rounds(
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
enum Undo {
    /// a set was appended
    Pushed,
    /// set `p` held these nodes
    Replaced(u32, Vec<u32>),
}

/// Scratch of [`relief_step`] (kept across steps: no allocation per step).
struct ReliefScratch {
    steiner: SteinerScratch,
    rebuild: RebuildScratch,
    /// the candidate at hand and the best so far
    candidate: FlatSets,
    best: FlatSets,
    counts: SetCounts,
    /// the nodes of every set changed so far
    touched: Vec<bool>,
}

/// One change of [`relieve_worst`] at the worst agent `w` (dimension
/// `dmax`): the cheapest rebuild that lowers `D(P_w)` and lifts no agent to
/// `dmax`, or else (`allow_merges`) the best merge at `w`. Whether one was
/// applied; `log` (if given) gets what it changed.
#[allow(clippy::too_many_arguments)]
fn relief_step(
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
fn unique_pairs(req: &Requirement, cover: &Cover, p: u32, out: &mut Vec<(u32, u32)>) {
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

/// Scratch of [`rebuild_avoiding`]: the unique pairs of the set at hand
/// (see [`unique_pairs`]) and the grouping's buffers.
#[derive(Default)]
struct RebuildScratch {
    unique: Vec<(u32, u32)>,
    /// the nodes of the unique pairs (ascending) and the pairs as indices
    /// into it
    nodes: Vec<u32>,
    edges: Vec<(u32, u32)>,
    with_w: Vec<u32>,
    /// union-find over `nodes` (a root is its group's first node), which
    /// nodes have a pair not at the avoided node, and the groups' lists
    root: Vec<usize>,
    active: Vec<bool>,
    head: Vec<usize>,
    tail: Vec<usize>,
    next: Vec<usize>,
    /// (group root, node), sorted: the groups one after another
    grouped: Vec<(usize, u32)>,
    /// the terminals of the group at hand
    terminals: Vec<u32>,
    /// the change of `D` per node under the rebuild at hand (zero
    /// elsewhere), and the nodes it holds
    change: Vec<i64>,
    touched: Vec<u32>,
}

impl RebuildScratch {
    /// The unique pairs of set `p` (see [`unique_pairs`]) and their
    /// nodes, for every rebuild of `p`.
    fn prepare(&mut self, req: &Requirement, cover: &Cover, p: u32) {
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
    fn lift(&mut self, cover: &Cover, v: u32, by: i64, dmax: usize) -> bool {
        let c = &mut self.change[v as usize];
        if *c == 0 {
            self.touched.push(v);
        }
        *c += by;
        cover.d(v as usize) as i64 + *c < dmax as i64
    }

    /// Every change back to zero.
    fn reset(&mut self) {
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
fn rebuild_avoiding(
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
fn rebuild_within(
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
    fn find(root: &mut [usize], mut x: usize) -> usize {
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

#[cfg(test)]
mod tests {
    use super::*;
    use cover_graph::{random_grid, rewire_communication, CommNetwork, PhysicalNetwork};

    /// A random grid of `nn` nodes (mean degree 3, `seed`) and a
    /// communication network at `similarity` (`comm_seed`).
    fn networks(
        nn: usize,
        similarity: f64,
        seed: u64,
        comm_seed: u64,
    ) -> (PhysicalNetwork, CommNetwork) {
        let pl = random_grid(nn, 3.0, seed);
        let cl = rewire_communication(nn, &pl, similarity, comm_seed);
        (
            PhysicalNetwork::from_edges(nn, &pl, false).unwrap(),
            CommNetwork::from_edges(nn, &cl).unwrap(),
        )
    }

    /// Merges under a cap never lift an agent above it, never raise the
    /// total and keep the cover valid.
    #[test]
    fn capped_merges_respect_the_cap() {
        let mut binding = 0;
        for seed in 0..12u64 {
            let nn = 60;
            let (p, c) = networks(nn, 0.7, seed, 100 + seed);
            let problem = CoverProblem::new(&p, &c).unwrap();
            let sets = PairMerge::default()
                .solve(&problem)
                .unwrap()
                .info
                .phase1_sets
                .unwrap();
            let start = Cover::from_sets(nn, sets).unwrap();
            let max0 = start.d_all().iter().copied().max().unwrap();
            let mut free = start.clone();
            merge_phase(
                &mut free,
                &PairMergeSettings::default(),
                Cap::None,
                None,
                &mut SolveInfo::new("t"),
            );
            for cap in [max0 / 2, max0 - 2, max0 + 3] {
                let mut cover = start.clone();
                merge_phase(
                    &mut cover,
                    &PairMergeSettings::default(),
                    Cap::Lift(cap),
                    None,
                    &mut SolveInfo::new("t"),
                );
                cover.compact();
                assert!(crate::validate(&problem, &cover).is_empty(), "seed {seed}");
                assert!(cover.total() <= start.total(), "seed {seed}");
                let limit = |v: usize| cap.max(start.d(v));
                assert!(
                    (0..nn).all(|v| cover.d(v) <= limit(v)),
                    "seed {seed}, cap {cap}"
                );
                if (0..nn).any(|v| free.d(v) > limit(v)) {
                    binding += 1;
                }
            }
        }
        // the cap binds: without it some agent ends higher on some networks
        assert!(binding > 0, "no network exercises the cap");
    }

    /// After the relief and after merges, pruning only around the nodes
    /// they mark gives what a whole prune gives, and capped merges started
    /// around the nodes changed since the merge phase give what capped
    /// merges over every node give.
    #[test]
    fn work_limited_to_what_changed_gives_the_same_covers() {
        // steps that the same step around no node at all gets wrong: the
        // marks are what makes those right
        let (mut prunes_matter, mut merges_matter, mut pruned_sets) = (0, 0, 0);
        let blind = vec![false; 80];
        for seed in 0..8u64 {
            let nn = 80;
            let (p, c) = networks(nn, 0.6 + 0.05 * seed as f64, seed, 300 + seed);
            let problem = CoverProblem::new(&p, &c).unwrap();
            let req = requirement_adjacency(nn, &problem.requirement_pairs());
            let sets = PairMerge::default()
                .solve(&problem)
                .unwrap()
                .info
                .phase1_sets
                .unwrap();
            let ms = PairMergeSettings::default();
            let mut cover = Cover::from_sets(nn, sets).unwrap();
            merge_phase(&mut cover, &ms, Cap::None, None, &mut SolveInfo::new("t"));
            cover.compact();
            let mut since = vec![false; nn];
            let merged = cover.clone();
            prune_near(&problem, &mut cover, None, Some(&mut since));
            // every set the prune changed (or removed) is marked
            let gone: Vec<&Vec<u32>> = merged
                .sets()
                .iter()
                .filter(|s| !cover.sets().contains(s))
                .collect();
            pruned_sets += gone.len();
            for s in gone
                .iter()
                .copied()
                .chain(cover.sets().iter().filter(|s| !merged.sets().contains(s)))
            {
                assert!(s.iter().all(|&v| since[v as usize]), "seed {seed}: {s:?}");
            }
            // a prune limited to `marks` against a whole one
            let mut check_prune = |cover: &mut Cover, marks: &[bool], what: &str| {
                let mut whole = cover.clone();
                let a = prune(&problem, &mut whole);
                let mut unmarked = cover.clone();
                prune_near(&problem, &mut unmarked, Some(&blind), None);
                prunes_matter += usize::from(unmarked != whole);
                let b = prune_near(&problem, cover, Some(marks), None);
                assert_eq!(*cover, whole, "seed {seed}, {what}");
                assert_eq!(a, b, "seed {seed}, {what}");
            };
            for objective in [CoverObjective::Max, CoverObjective::Mix(0.8)] {
                let mut relieved = cover.clone();
                let mut since = since.clone();
                let touched = relieve_worst(&problem, &req, &mut relieved, true, objective);
                relieved.compact();
                let mut marked = relieved.clone();
                prune_near(&problem, &mut marked, Some(&touched), Some(&mut since));
                check_prune(&mut relieved, &touched, "relief");
                assert_eq!(marked, relieved);
                since.iter_mut().zip(&touched).for_each(|(s, t)| *s |= t);
                // merges capped at the worst agent
                let cap = Cap::Lift(worst(&relieved));
                let mut whole = relieved.clone();
                merge_phase(&mut whole, &ms, cap, None, &mut SolveInfo::new("t"));
                let mut unmarked = relieved.clone();
                merge_phase(
                    &mut unmarked,
                    &ms,
                    cap,
                    Some(&blind),
                    &mut SolveInfo::new("t"),
                );
                merges_matter += usize::from(unmarked != whole);
                let info = &mut SolveInfo::new("t");
                let touched = merge_phase(&mut relieved, &ms, cap, Some(&since), info);
                assert_eq!(relieved, whole, "seed {seed}, {objective:?}, capped merges");
                relieved.compact();
                check_prune(&mut relieved, &touched, "capped merges");
            }
        }
        assert!(pruned_sets > 0, "the first prunes changed nothing");
        assert!(prunes_matter > 0, "no prune here depends on the marks");
        assert!(
            merges_matter > 0,
            "no merge phase here depends on the marks"
        );
    }

    /// The change of the total counted without the union is the one
    /// counted over it, also across the wrap of the count generations.
    #[test]
    fn total_delta_is_the_merge_delta_by_the_total() {
        let mut checked = 0;
        let mut counts = SetCounts {
            generation: u32::MAX - 5,
            ..SetCounts::default()
        };
        let mut other = SetCounts::default();
        let (mut union, mut inside) = (Vec::new(), Vec::new());
        for seed in 0..4u64 {
            let nn = 60;
            let (p, c) = networks(nn, 0.7, seed, 400 + seed);
            let problem = CoverProblem::new(&p, &c).unwrap();
            let sol = PairMerge::default().solve(&problem).unwrap();
            let phase1 = Cover::from_sets(nn, sol.info.phase1_sets.unwrap()).unwrap();
            for cover in [&phase1, &sol.cover] {
                for i in 0..nn {
                    let ps = cover.memberships(i);
                    for (x, &a) in ps.iter().enumerate() {
                        for &b in &ps[x + 1..] {
                            let (sa, sb) = (cover.set(a as usize), cover.set(b as usize));
                            union_into(sa, sb, &mut union);
                            let want = merge_delta(
                                cover,
                                &union,
                                CoverObjective::Total,
                                (&mut other, &mut inside),
                            );
                            let (size, got) = total_delta(cover, sa, sb, &mut counts);
                            assert_eq!(size, union.len(), "seed {seed}, sets {a} {b}");
                            assert!((got - want).abs() < 0.5, "seed {seed}: {got} vs {want}");
                            checked += 1;
                        }
                    }
                }
            }
        }
        assert!(
            counts.generation < u32::MAX / 2,
            "the generations did not wrap"
        );
        assert!(checked > 100, "only {checked} pairs");
    }

    /// A rebuild is accepted exactly when it keeps every agent below
    /// `dmax`: at the largest `D` it makes it fails, one above it gives
    /// the same sets.
    #[test]
    fn rebuilds_stop_at_the_first_agent_they_lift_to_the_maximum() {
        let mut checked = 0;
        for seed in 0..6u64 {
            let nn = 50;
            let (p, c) = networks(nn, 0.7, seed, 200 + seed);
            let problem = CoverProblem::new(&p, &c).unwrap();
            let cover = PairMerge::default().solve(&problem).unwrap().cover;
            let req = requirement_adjacency(nn, &problem.requirement_pairs());
            let mut sc = SteinerScratch::new(nn);
            let mut rs = RebuildScratch::default();
            let (mut out, mut again) = (FlatSets::default(), FlatSets::default());
            for q in 0..cover.sets().len() as u32 {
                rs.prepare(&req, &cover, q);
                for &u in cover.set(q as usize) {
                    let free = usize::MAX / 4;
                    let rebuild = |dmax, rs: &mut RebuildScratch, sc: &mut _, out: &mut _| {
                        rebuild_avoiding(&c, &cover, q, u, dmax, i64::MAX, (sc, rs), out)
                    };
                    if !rebuild(free, &mut rs, &mut sc, &mut out) {
                        continue;
                    }
                    // the largest D the rebuild makes, counted here
                    let set = cover.set(q as usize);
                    let top = (0..nn as u32)
                        .filter(|v| set.contains(v) || out.iter().any(|s| s.contains(v)))
                        .map(|v| {
                            let without = if set.contains(&v) { set.len() } else { 0 };
                            let with: usize = out
                                .iter()
                                .filter(|s| s.contains(&v))
                                .map(<[u32]>::len)
                                .sum();
                            cover.d(v as usize) - without + with
                        })
                        .max()
                        .unwrap();
                    assert!(
                        !rebuild(top, &mut rs, &mut sc, &mut again),
                        "seed {seed}, set {q}, node {u}"
                    );
                    assert!(
                        rebuild(top + 1, &mut rs, &mut sc, &mut again),
                        "seed {seed}, set {q}, node {u}"
                    );
                    assert!(again.iter().eq(out.iter()), "seed {seed}");
                    assert!(rs.change.iter().all(|&x| x == 0) && rs.touched.is_empty());
                    checked += 1;
                }
            }
        }
        assert!(checked > 100, "only {checked} rebuilds");
    }
}
