//! A whole cover job, as `cbdo cover` and the Python package run it: the
//! strategy of MODEL.md §3 (or a peer) with its settings, then every check
//! (validity, the Pareto moves, the statistics, the bounds) in one
//! [`CoverReport`].

use std::time::Duration;

use cover_graph::similarity;
use serde::Serialize;

use crate::{
    lower_bounds, pareto_check, prune, validate, CoverError, CoverObjective, CoverProblem,
    CoverSolution, CoverStats, CoverStrategy, Exact, ExactSettings, LowerBounds, MultiStart,
    MultiStartSettings, PairMerge, PairMergeSettings, PaperGreedy, PaperGreedySettings, ParetoMove,
    Violation,
};

/// Which strategy a [`CoverJob`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StrategyKind {
    /// The paper's coverage algorithm (MODEL.md §3).
    Paper,
    /// [`PairMerge`].
    PairMerge,
    /// [`Exact`] branch and bound.
    Exact,
}

impl std::str::FromStr for StrategyKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "paper" => Ok(Self::Paper),
            "pair-merge" => Ok(Self::PairMerge),
            "exact" => Ok(Self::Exact),
            _ => Err(format!(
                "expected the strategy paper, pair-merge or exact, got '{s}'"
            )),
        }
    }
}

/// Parses an objective: `total`, `max`, `mix:W` with `W` in `[0, 1]` or
/// `budget:S` with `S` a positive number of states.
///
/// # Errors
/// A message saying what is wrong.
pub fn parse_objective(s: &str) -> Result<CoverObjective, String> {
    match s {
        "total" => Ok(CoverObjective::Total),
        "max" => Ok(CoverObjective::Max),
        _ if s.starts_with("budget:") => match s["budget:".len()..].parse::<usize>() {
            Ok(b) if b > 0 => Ok(CoverObjective::Budget(b)),
            _ => Err(format!(
                "the budget of budget:S must be a positive whole number of states, got '{}'",
                &s["budget:".len()..]
            )),
        },
        _ => {
            let w = s
                .strip_prefix("mix:")
                .ok_or_else(|| format!("expected total, max, mix:W or budget:S, got '{s}'"))?;
            match w.parse::<f64>() {
                Ok(w) if (0.0..=1.0).contains(&w) => Ok(CoverObjective::Mix(w)),
                _ => Err(format!(
                    "the weight of mix:W must be a number in [0, 1], got '{w}'"
                )),
            }
        }
    }
}

/// How an objective is written (the inverse of [`parse_objective`]).
pub fn objective_name(o: CoverObjective) -> String {
    match o {
        CoverObjective::Total => "total".into(),
        CoverObjective::Max => "max".into(),
        CoverObjective::Mix(w) => format!("mix:{w}"),
        CoverObjective::Budget(b) => format!("budget:{b}"),
    }
}

/// [`crate::CoverCost::of`]'s messages, by chunks of nodes on the thread
/// pool.
fn messages(cover: &crate::Cover, comm: &cover_graph::CommNetwork) -> usize {
    let nodes = cover.nodes().min(comm.nodes());
    crate::cover::in_chunks(
        nodes,
        MESSAGE_CHUNK,
        || (),
        |_, from, out| {
            out.push(crate::objective::messages_from(cover, comm, from));
        },
    )
    .into_iter()
    .sum()
}

/// Nodes per task of [`messages`].
const MESSAGE_CHUNK: usize = 4096;

/// A cover job: the strategy and every setting of `cbdo cover`.
#[derive(Debug, Clone, PartialEq)]
pub struct CoverJob {
    /// The strategy (default: the paper's).
    pub strategy: StrategyKind,
    /// What pair-merge, exact and the restarts minimise; a budget is in
    /// states (counted with `n`). Default: total.
    pub objective: CoverObjective,
    /// State dimension per subsystem, for the statistics and budgets
    /// (default 2).
    pub n: usize,
    /// Stop the paper's algorithm after phase 1 (no merging).
    pub phase1_only: bool,
    /// Limit on the merge candidates `|M_i|` of one node (default 4096).
    pub merge_limit: usize,
    /// Apply improving Pareto moves until none is left.
    pub prune: bool,
    /// Extra starts on random relabellings (paper and pair-merge).
    pub restarts: usize,
    /// Seed of the relabellings.
    pub seed: u64,
    /// Wall-time budget of the exact search (default 60 s).
    pub time_limit: Duration,
}

impl Default for CoverJob {
    fn default() -> Self {
        Self {
            strategy: StrategyKind::Paper,
            objective: CoverObjective::Total,
            n: 2,
            phase1_only: false,
            merge_limit: 4096,
            prune: false,
            restarts: 0,
            seed: 0,
            time_limit: Duration::from_secs(60),
        }
    }
}

/// What pruning ([`CoverJob::prune`]) did.
#[derive(Debug, Clone, Serialize)]
pub struct PruneSummary {
    /// Sets deleted.
    pub sets_deleted: usize,
    /// Set memberships deleted.
    pub nodes_deleted: usize,
}

/// A cover and every check of it. Serialized, it is `cbdo cover --json`'s
/// file.
#[derive(Debug, Clone, Serialize)]
pub struct CoverReport {
    /// Node count.
    pub nodes: usize,
    /// The strategy's name (with its restarts).
    pub strategy: String,
    /// `exact` only: whether the search proved the cover optimal.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub proven_optimal: Option<bool>,
    /// With restarts only: the extra starts...
    #[serde(skip_serializing_if = "Option::is_none")]
    pub restarts: Option<usize>,
    /// ... and their seed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// The cover sets `P^(p)`, in the strategy's order.
    pub sets: Vec<Vec<u32>>,
    /// `D(P_i)` per agent (observer nodes).
    pub d: Vec<usize>,
    /// No violation of MODEL.md §2.
    pub valid: bool,
    /// The violations, as sentences.
    pub validity_errors: Vec<String>,
    /// Improving Pareto moves left.
    pub pareto_moves: Vec<ParetoMove>,
    /// `S_pc`.
    pub similarity: f64,
    /// Dimension statistics.
    pub stats: CoverStats,
    /// The merge limit used.
    pub merge_limit: usize,
    /// Nodes whose merge candidates were cut at the limit, ascending.
    pub merge_limit_hit: Vec<u32>,
    /// What pruning did, if asked.
    pub pruned: Option<PruneSummary>,
    /// Messages per observer step.
    pub messages: usize,
    /// The improved per-agent lower bounds (observer nodes).
    pub lower_bound_improved: Vec<usize>,
    /// The violations themselves.
    #[serde(skip)]
    pub violations: Vec<Violation>,
    /// All lower bounds.
    #[serde(skip)]
    pub bounds: LowerBounds,
    /// Time spent solving (and pruning).
    #[serde(skip)]
    pub solve_time: Duration,
}

impl CoverJob {
    /// Refuses settings that do nothing or cannot work, with the
    /// command-line program's words.
    fn check(&self) -> Result<(), CoverError> {
        let bad = |m: String| Err(CoverError::Unsupported(m));
        if self.n == 0 {
            return bad("--n must be at least 1".into());
        }
        let ranks = !matches!(
            self.objective,
            CoverObjective::Total | CoverObjective::Budget(_)
        );
        if self.strategy == StrategyKind::Paper && self.restarts == 0 && ranks {
            return bad(format!(
                "--objective {} does nothing here: the paper's algorithm minimises no objective; \
                 use --strategy pair-merge or exact, or --restarts R (the best of R + 1 starts by it)",
                objective_name(self.objective)
            ));
        }
        if let CoverObjective::Budget(states) = self.objective {
            if self.strategy != StrategyKind::PairMerge {
                return bad(format!(
                    "--objective budget:{states} needs --strategy pair-merge"
                ));
            }
        }
        if self.time_limit.is_zero() {
            return bad("--time-limit must be a positive number of seconds".into());
        }
        if self.restarts > 0 && self.strategy == StrategyKind::Exact {
            return bad(
                "--restarts does not apply to --strategy exact (its cover is optimal from any start)"
                    .into(),
            );
        }
        Ok(())
    }

    /// The objective the solvers see: a budget in observer nodes.
    fn node_objective(&self) -> CoverObjective {
        match self.objective {
            CoverObjective::Budget(states) => CoverObjective::Budget(states / self.n),
            o => o,
        }
    }

    /// Solves (reporting the starts finished to `progress` when there are
    /// restarts), prunes if asked and computes every check.
    ///
    /// # Errors
    /// Settings that do nothing or cannot work ([`CoverError::Unsupported`]);
    /// the strategy's errors.
    pub fn run(
        &self,
        problem: &CoverProblem<'_>,
        progress: &(dyn Fn(usize) + Sync),
    ) -> Result<CoverReport, CoverError> {
        self.check()?;
        // the lower bounds and the similarity need no cover: computed
        // beside the solve
        let (solved, (bounds, sim)) = rayon::join(
            || {
                let t = std::time::Instant::now();
                let (name, mut sol, proven) = self.solve(problem, progress)?;
                let pruned = self.prune.then(|| prune(problem, &mut sol.cover));
                Ok::<_, CoverError>((name, sol, proven, pruned, t.elapsed()))
            },
            || {
                rayon::join(
                    || lower_bounds(problem),
                    || similarity(problem.physical(), problem.communication()),
                )
            },
        );
        let (name, sol, proven, pruned, solve_time) = solved?;
        let mut report = self.report(problem, sol, proven, pruned, (bounds, sim));
        report.strategy = name;
        report.solve_time = solve_time;
        Ok(report)
    }

    /// The strategy's name, its solution and (exact only) whether it is
    /// proven optimal.
    fn solve(
        &self,
        problem: &CoverProblem<'_>,
        progress: &(dyn Fn(usize) + Sync),
    ) -> Result<(String, CoverSolution, Option<bool>), CoverError> {
        let objective = self.node_objective();
        let starts = MultiStartSettings {
            restarts: self.restarts,
            seed: self.seed,
            objective,
        };
        fn one<S: CoverStrategy + Sync>(
            s: S,
            starts: MultiStartSettings,
            problem: &CoverProblem<'_>,
            progress: &(dyn Fn(usize) + Sync),
        ) -> Result<(String, CoverSolution, Option<bool>), CoverError> {
            if starts.restarts == 0 {
                return Ok((s.name().to_string(), s.solve(problem)?, None));
            }
            let m = MultiStart::new(s, starts);
            let sol = m.solve_reporting(problem, progress)?;
            Ok((m.name().to_string(), sol, None))
        }
        match self.strategy {
            StrategyKind::Exact => {
                let exact = Exact {
                    settings: ExactSettings {
                        objective,
                        time_limit: Some(self.time_limit),
                        ..Default::default()
                    },
                };
                let sol = exact.solve(problem)?;
                let proven = sol.info.proven_optimal;
                Ok((exact.name().to_string(), sol, proven))
            }
            StrategyKind::PairMerge => {
                let settings = PairMergeSettings {
                    objective,
                    ..Default::default()
                };
                one(PairMerge { settings }, starts, problem, progress)
            }
            StrategyKind::Paper => {
                let paper = PaperGreedy::new(PaperGreedySettings {
                    merge_limit: self.merge_limit,
                    phase1_only: self.phase1_only,
                    // the report does not show the cover after phase 1
                    record_phase1: false,
                });
                one(paper, starts, problem, progress)
            }
        }
    }

    fn report(
        &self,
        problem: &CoverProblem<'_>,
        sol: CoverSolution,
        proven: Option<bool>,
        pruned: Option<crate::PruneReport>,
        (bounds, similarity): (LowerBounds, f64),
    ) -> CoverReport {
        let cover = &sol.cover;
        // the checks of the cover, side by side
        let ((violations, pareto_moves), (stats, messages)) = rayon::join(
            || rayon::join(|| validate(problem, cover), || pareto_check(problem, cover)),
            || {
                rayon::join(
                    || CoverStats::new(problem, cover, self.n),
                    || messages(cover, problem.communication()),
                )
            },
        );
        let d = cover.d_all().to_vec();
        let mut hits = sol.info.merge_limit_hit;
        hits.sort_unstable();
        let with_restarts = self.restarts > 0;
        CoverReport {
            nodes: problem.nodes(),
            strategy: sol.info.strategy,
            proven_optimal: proven,
            restarts: with_restarts.then_some(self.restarts),
            seed: with_restarts.then_some(self.seed),
            // moved, not copied: 15,000 small vectors on a 25,000-node grid
            sets: sol.cover.into_sets(),
            d,
            valid: violations.is_empty(),
            validity_errors: violations.iter().map(|v| v.to_string()).collect(),
            pareto_moves,
            similarity,
            stats,
            merge_limit: self.merge_limit,
            merge_limit_hit: hits,
            pruned: pruned.map(|r| PruneSummary {
                sets_deleted: r.sets_deleted,
                nodes_deleted: r.nodes_deleted,
            }),
            messages,
            lower_bound_improved: bounds.improved.clone(),
            violations,
            bounds,
            solve_time: Duration::ZERO,
        }
    }
}
