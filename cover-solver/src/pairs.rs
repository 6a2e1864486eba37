//! A cover strategy that beats the paper's greedy: one small set per
//! physical requirement, then merges that pay off, then Pareto pruning.

use cover_graph::{path_union, BfsScratch};

use crate::cover::is_subset;
use crate::{
    prune, Cover, CoverError, CoverObjective, CoverProblem, CoverSolution, CoverStrategy, SolveInfo,
};

/// Settings of [`PairMerge`].
#[derive(Debug, Clone, PartialEq)]
pub struct PairMergeSettings {
    /// What the merges minimise (default: total observer states).
    pub objective: CoverObjective,
    /// Largest set the merge phase may create (default 12).
    pub max_set: usize,
}

impl Default for PairMergeSettings {
    fn default() -> Self {
        PairMergeSettings {
            objective: CoverObjective::Total,
            max_set: 12,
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
/// 3. applies the Pareto moves ([`prune`]).
///
/// Small sets are what the quadratic cost rewards: a set of `s` nodes costs
/// `s^2` states, paid by each of its members. Deterministic (no
/// randomness); always valid (every pair is covered by a connected set).
///
/// # Complexity
/// One early-stopping BFS per uncovered pair; a merge pass examines the
/// pairs of sets sharing a node (`sum_i |P_i|^2` candidates, each costing
/// about the sizes of the sets involved).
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
        let (phys, comm) = (problem.physical(), problem.communication());
        let n = problem.nodes();
        let mut info = SolveInfo::new(self.name());
        let mut cover = Cover::empty(n);
        let mut scratch = BfsScratch::new(n);
        let mut path = Vec::new();
        let mut pairs: Vec<(u32, u32)> = (0..n)
            .flat_map(|i| {
                phys.neighbors(i)
                    .iter()
                    .map(move |&j| ((i as u32).min(j), (i as u32).max(j)))
            })
            .collect();
        pairs.sort_unstable();
        pairs.dedup();
        for &(i, j) in &pairs {
            if cover.shared_sets(i as usize, j as usize) > 0 {
                continue;
            }
            path_union(comm, i, &[j], &mut scratch, &mut path);
            cover.push_set(path.clone());
        }
        for i in 0..n {
            if cover.memberships(i).is_empty() {
                cover.push_set(vec![i as u32]);
                info.singletons_added += 1;
            }
        }
        info.phase1_sets = Some(cover.sets().to_vec());
        merge_phase(&mut cover, &self.settings, &mut info);
        cover.compact();
        prune(problem, &mut cover);
        Ok(CoverSolution { cover, info })
    }
}

/// Greedy merging by objective decrease, in passes over the nodes: at node
/// `i`, the best merge of two sets of `P_i` is applied while one pays;
/// passes repeat until one applies nothing (each merge lowers the
/// objective, so this ends).
fn merge_phase(cover: &mut Cover, s: &PairMergeSettings, info: &mut SolveInfo) {
    let nodes = cover.nodes();
    let mut union = Vec::new();
    loop {
        let mut changed = false;
        for i in 0..nodes {
            loop {
                let ps = cover.memberships(i).to_vec();
                let mut best: Option<(f64, u32, u32)> = None;
                for (x, &a) in ps.iter().enumerate() {
                    for &b in &ps[x + 1..] {
                        let (sa, sb) = (cover.set(a as usize), cover.set(b as usize));
                        if sa.len() + sb.len() > s.max_set + 1 {
                            continue;
                        }
                        union.clear();
                        union.extend_from_slice(sa);
                        union.extend_from_slice(sb);
                        union.sort_unstable();
                        union.dedup();
                        if union.len() > s.max_set {
                            continue;
                        }
                        let delta = merge_delta(cover, &union, s.objective);
                        if delta < -1e-9 && best.is_none_or(|(d, _, _)| delta < d) {
                            best = Some((delta, a, b));
                        }
                    }
                }
                let Some((_, a, b)) = best else { break };
                union.clear();
                union.extend_from_slice(cover.set(a as usize));
                union.extend_from_slice(cover.set(b as usize));
                union.sort_unstable();
                union.dedup();
                let u = union.clone();
                // delete every set inside U (including b), then a becomes U
                let mut inside: Vec<u32> = u
                    .iter()
                    .flat_map(|&v| cover.memberships(v as usize).to_vec())
                    .collect();
                inside.sort_unstable();
                inside.dedup();
                for q in inside {
                    if q != a && is_subset(cover.set(q as usize), &u) {
                        cover.replace_set(q as usize, Vec::new());
                    }
                }
                let size = u.len();
                cover.replace_set(a as usize, u);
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
}

/// Change of the objective if `u` replaces every set contained in it.
fn merge_delta(cover: &Cover, u: &[u32], objective: CoverObjective) -> f64 {
    let mut inside: Vec<u32> = u
        .iter()
        .flat_map(|&v| cover.memberships(v as usize).iter().copied())
        .collect();
    inside.sort_unstable();
    inside.dedup();
    inside.retain(|&q| is_subset(cover.set(q as usize), u));
    let removed: Vec<usize> = inside
        .iter()
        .map(|&q| cover.set(q as usize).len())
        .collect();
    let total_delta =
        (u.len() * u.len()) as f64 - removed.iter().map(|&s| (s * s) as f64).sum::<f64>();
    match objective {
        CoverObjective::Total => total_delta,
        CoverObjective::Max | CoverObjective::Mix(_) => {
            // new D of the members of U; others unchanged
            let mut new_max_u = 0usize;
            for &v in u {
                let mut d = cover.d(v as usize) + u.len();
                for &q in cover.memberships(v as usize) {
                    if inside.binary_search(&q).is_ok() {
                        d -= cover.set(q as usize).len();
                    }
                }
                new_max_u = new_max_u.max(d);
            }
            let old_max_u = u.iter().map(|&v| cover.d(v as usize)).max().unwrap_or(0);
            let max_delta = new_max_u as f64 - old_max_u as f64;
            match objective {
                CoverObjective::Max => max_delta + 1e-6 * total_delta,
                CoverObjective::Mix(w) => {
                    w * total_delta / cover.nodes().max(1) as f64 + (1.0 - w) * max_delta
                }
                CoverObjective::Total => unreachable!("handled above"),
            }
        }
    }
}
