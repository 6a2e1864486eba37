//! A cover strategy that beats the paper's greedy: one small set per
//! physical requirement, then merges that pay off, then Pareto pruning.

use cover_graph::{path_union, BfsScratch};

use crate::check::prune_near;
use crate::{
    prune, Cover, CoverCost, CoverError, CoverObjective, CoverProblem, CoverSolution,
    CoverStrategy, SolveInfo,
};

mod budget;
mod merge;
mod rebuild;
mod relief;
#[cfg(test)]
mod tests;

use budget::*;
use merge::*;
use rebuild::*;
use relief::*;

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
