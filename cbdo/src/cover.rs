//! `cbdo cover`.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::Args;
use cover_graph::similarity;
use cover_solver::{
    pareto_check, prune, validate, CoverProblem, CoverStats, CoverStrategy, PaperGreedy,
    PaperGreedySettings,
};
use serde::Serialize;

use super::output::Staging;
use super::CliError;

/// Compute the cover of a network pair and report its quality.
///
/// Reads the physical network (whose state enters whose dynamics) and the
/// communication network (who can talk to whom; undirected, connected),
/// runs the paper's coverage algorithm (MODEL.md §3), checks the result for
/// validity and local Pareto-optimality and prints a summary: observer
/// dimension per agent (max / mean / min) against the traditional observer
/// (n·N on every agent) and against the per-agent lower bound n·|N_i ∪ {i}|.
///
/// Example:
///
///   cbdo cover --physical data/grids/case118.csv --comm data/grids/case118.comm.csv --json cover.json
#[derive(Debug, Args)]
pub struct CoverArgs {
    /// Physical network edge list.
    #[arg(long, value_name = "FILE")]
    physical: PathBuf,
    /// Communication network edge list (undirected, connected, no self-loops).
    #[arg(long, value_name = "FILE")]
    comm: PathBuf,
    /// Read physical edges `s,t` as directed: s's state enters t's dynamics.
    #[arg(long)]
    directed: bool,
    /// Node count (default: the largest id in either file + 1).
    #[arg(long, value_name = "N")]
    nodes: Option<usize>,
    /// State dimension of each subsystem, for the statistics, in [1, 1000].
    #[arg(long = "n", value_name = "DIM", default_value_t = 2, value_parser = super::ranges::dimension)]
    n: usize,
    /// Stop after phase 1 (no merging), as the paper's "before merging".
    #[arg(long)]
    phase1_only: bool,
    /// Limit on the merge candidates |M_i| of one node.
    #[arg(long, value_name = "K", default_value_t = 4096)]
    merge_limit: usize,
    /// Apply improving Pareto moves until none is left.
    #[arg(long)]
    prune: bool,
    /// Cover strategy: paper (MODEL.md §3, the default), pair-merge (one
    /// set per physical pair, merged where it lowers the objective, then
    /// pruned: about 20 % fewer states on the grids) or exact (the optimum
    /// by branch and bound; networks up to about 20 nodes, at most 64).
    #[arg(long, value_name = "NAME", default_value = "paper", value_parser = ["paper", "pair-merge", "exact"])]
    strategy: String,
    /// What pair-merge and exact minimise: total (observer states of all
    /// agents), max (the worst agent's observer states), mix:W, the
    /// weighted `W * total / N + (1 - W) * max` with W in [0, 1] (e.g.
    /// mix:0.8 trades a little of the total for a lower worst agent: on
    /// case118 1652 states, worst agent 44, against the paper's 2082 and
    /// 64), or
    /// budget:S, the total with no agent above S observer states (counted
    /// with --n; pair-merge only), e.g. budget:44.
    #[arg(long, value_name = "OBJ", default_value = "total", value_parser = parse_objective)]
    objective: cover_solver::CoverObjective,
    /// Extra starts of the paper's or pair-merge's solver on random
    /// relabellings of the nodes (which change every tie-break: the order
    /// of the pairs, which shortest path, which of two equal merges); the
    /// best cover by --objective is kept (ties: the lower worst agent,
    /// then the lower total). Never worse than no restarts, and about
    /// R + 1 times the work, shared among the threads. E.g. case118 with
    /// pair-merge and budget:44 gives 1708 states alone and 1654 with
    /// --restarts 32.
    #[arg(long, value_name = "R", default_value_t = 0)]
    restarts: usize,
    /// Seed of the relabellings of --restarts (the same seed, the same
    /// cover).
    #[arg(long, value_name = "S", default_value_t = 0)]
    seed: u64,
    /// Wall-time budget of the exact search, in seconds; when it runs out
    /// the best cover found is reported as not proven optimal.
    #[arg(
        long,
        value_name = "SECONDS",
        default_value_t = 60.0,
        allow_negative_numbers = true
    )]
    time_limit: f64,
    /// Write the cover and its statistics as JSON to this file.
    #[arg(long, value_name = "OUT")]
    json: Option<PathBuf>,
}

#[derive(Serialize)]
struct CoverJson<'a> {
    nodes: usize,
    strategy: &'a str,
    /// `exact` only: whether the search proved the cover optimal.
    #[serde(skip_serializing_if = "Option::is_none")]
    proven_optimal: Option<bool>,
    /// `--restarts` only: the extra starts and their seed.
    #[serde(skip_serializing_if = "Option::is_none")]
    restarts: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    seed: Option<u64>,
    sets: &'a [Vec<u32>],
    d: &'a [usize],
    valid: bool,
    validity_errors: Vec<String>,
    pareto_moves: &'a [cover_solver::ParetoMove],
    similarity: f64,
    stats: &'a CoverStats,
    merge_limit: usize,
    merge_limit_hit: Vec<u32>,
    pruned: Option<PruneJson>,
    messages: usize,
    lower_bound_improved: &'a [usize],
}

#[derive(Serialize)]
struct PruneJson {
    sets_deleted: usize,
    nodes_deleted: usize,
}

/// `total`, `max`, `mix:W` with `W` in `[0, 1]` or `budget:S` with `S` a
/// positive number of states (returned as `Budget(S)`, in states: `run`
/// turns it into observer nodes with `--n`).
fn parse_objective(s: &str) -> Result<cover_solver::CoverObjective, String> {
    use cover_solver::CoverObjective;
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

/// How the objective is named in messages.
fn objective_name(o: cover_solver::CoverObjective) -> String {
    match o {
        cover_solver::CoverObjective::Total => "total".into(),
        cover_solver::CoverObjective::Max => "max".into(),
        cover_solver::CoverObjective::Mix(w) => format!("mix:{w}"),
        cover_solver::CoverObjective::Budget(b) => format!("budget:{b}"),
    }
}

/// `inner` from several starts, with a progress bar of the starts on a
/// terminal: the strategy's name and its solution.
fn multi_start<S: CoverStrategy + Sync>(
    inner: S,
    starts: cover_solver::MultiStartSettings,
    problem: &CoverProblem<'_>,
) -> Result<(String, cover_solver::CoverSolution), CliError> {
    let m = cover_solver::MultiStart::new(inner, starts);
    let pb = indicatif::ProgressBar::new((m.settings.restarts as u64).saturating_add(1));
    pb.set_style(
        indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} starts {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_prefix(m.name().to_string());
    let sol = m.solve_reporting(problem, &|k| pb.set_position(k as u64));
    pb.finish_and_clear();
    Ok((m.name().to_string(), sol.map_err(CliError::input)?))
}

pub fn run(a: CoverArgs) -> Result<ExitCode, CliError> {
    let t0 = Instant::now();
    let (phys, comm) = super::read_networks(&a.physical, &a.comm, a.nodes, a.directed)?;
    let n_nodes = phys.nodes();
    let problem = CoverProblem::new(&phys, &comm).map_err(CliError::input)?;
    let t_read = t0.elapsed();

    let paper = PaperGreedy::new(PaperGreedySettings {
        merge_limit: a.merge_limit,
        phase1_only: a.phase1_only,
    });
    // a budget is given in states: the solvers count observer nodes
    if a.n == 0 {
        return Err(CliError::input("--n must be at least 1"));
    }
    if a.strategy == "paper"
        && a.restarts == 0
        && !matches!(
            a.objective,
            cover_solver::CoverObjective::Total | cover_solver::CoverObjective::Budget(_)
        )
    {
        return Err(CliError::input(format!(
            "--objective {} does nothing here: the paper's algorithm minimises no objective; \
             use --strategy pair-merge or exact, or --restarts R (the best of R + 1 starts by it)",
            objective_name(a.objective)
        )));
    }
    let objective = match a.objective {
        cover_solver::CoverObjective::Budget(states) => {
            if a.strategy != "pair-merge" {
                return Err(CliError::input(format!(
                    "--objective budget:{states} needs --strategy pair-merge"
                )));
            }
            cover_solver::CoverObjective::Budget(states / a.n)
        }
        o => o,
    };
    let pair = cover_solver::PairMerge {
        settings: cover_solver::PairMergeSettings {
            objective,
            ..Default::default()
        },
    };
    // try_from_secs_f64 refuses negative, non-finite and overflowing values
    let time_limit = std::time::Duration::try_from_secs_f64(a.time_limit)
        .ok()
        .filter(|d| !d.is_zero())
        .ok_or_else(|| {
            CliError::input(format!(
                "--time-limit must be a positive number of seconds (at most about 1.8e19), got {}",
                if a.time_limit.abs() < 1e9 {
                    a.time_limit.to_string()
                } else {
                    format!("{:e}", a.time_limit)
                }
            ))
        })?;
    let exact = cover_solver::Exact {
        settings: cover_solver::ExactSettings {
            objective,
            time_limit: Some(time_limit),
            ..Default::default()
        },
    };
    if a.restarts > 0 && a.strategy == "exact" {
        return Err(CliError::input(
            "--restarts does not apply to --strategy exact (its cover is optimal from any start)",
        ));
    }
    let starts = cover_solver::MultiStartSettings {
        restarts: a.restarts,
        seed: a.seed,
        objective,
    };
    let t1 = Instant::now();
    let mut proven: Option<bool> = None;
    let (strategy_name, mut sol) = match a.strategy.as_str() {
        "pair-merge" if a.restarts > 0 => multi_start(pair, starts, &problem)?,
        "pair-merge" => (
            pair.name().to_string(),
            pair.solve(&problem).map_err(CliError::input)?,
        ),
        "exact" => {
            let s = exact.search(&problem).map_err(CliError::input)?;
            proven = Some(s.optimal);
            (
                exact.name().to_string(),
                cover_solver::CoverSolution {
                    cover: s.cover,
                    info: cover_solver::SolveInfo::new(exact.name()),
                },
            )
        }
        _ if a.restarts > 0 => multi_start(paper, starts, &problem)?,
        _ => (
            paper.name().to_string(),
            paper.solve(&problem).map_err(CliError::input)?,
        ),
    };
    let pruned = a.prune.then(|| prune(&problem, &mut sol.cover));
    let t_solve = t1.elapsed();
    let violations = validate(&problem, &sol.cover);
    let moves = pareto_check(&problem, &sol.cover);
    let stats = CoverStats::new(&problem, &sol.cover, a.n);
    let cost = cover_solver::CoverCost::of(&sol.cover, &comm, a.n);
    let lb = cover_solver::lower_bounds(&problem);
    let sim = similarity(&phys, &comm);
    let mut hits = sol.info.merge_limit_hit.clone();
    hits.sort_unstable();

    if let Some(path) = &a.json {
        let j = CoverJson {
            nodes: n_nodes,
            strategy: &strategy_name,
            proven_optimal: proven,
            restarts: (a.restarts > 0).then_some(a.restarts),
            seed: (a.restarts > 0).then_some(a.seed),
            sets: sol.cover.sets(),
            d: sol.cover.d_all(),
            valid: violations.is_empty(),
            validity_errors: violations.iter().map(|v| v.to_string()).collect(),
            pareto_moves: &moves,
            similarity: sim,
            stats: &stats,
            merge_limit: a.merge_limit,
            merge_limit_hit: hits.clone(),
            pruned: pruned.as_ref().map(|r| PruneJson {
                sets_deleted: r.sets_deleted,
                nodes_deleted: r.nodes_deleted,
            }),
            messages: cost.messages,
            lower_bound_improved: &lb.improved,
        };
        let mut files = Staging::files();
        let tmp = files.stage(path.clone());
        let f = std::fs::File::create(&tmp).map_err(|e| Staging::failed(path, e))?;
        let mut w = std::io::BufWriter::new(f);
        serde_json::to_writer(&mut w, &j)
            .map_err(|e| Staging::failed(path, e))
            .and_then(|_| w.flush().map_err(|e| Staging::failed(path, e)))?;
        drop(w);
        files.commit()?;
    }

    let out = std::io::stdout();
    let mut o = out.lock();
    let pct = |x: f64| format!("{:+.2} %", x);
    let _ = writeln!(
        o,
        "networks: {} nodes; physical {} edges{}; communication {} edges; S_pc = {:.4}",
        n_nodes,
        phys.edge_count(),
        if a.directed { " (directed)" } else { "" },
        comm.edge_count(),
        sim
    );
    let _ = writeln!(
        o,
        "cover ({}{}): {} sets, largest {}, mean size {:.2}",
        strategy_name,
        if pruned.is_some() { " + prune" } else { "" },
        stats.sets_count,
        stats.max_set_size,
        stats.mean_set_size
    );
    match proven {
        Some(true) => {
            let _ = writeln!(
                o,
                "optimal for the {} objective (proven)",
                objective_name(a.objective)
            );
        }
        Some(false) => {
            let _ = writeln!(
                o,
                "NOT proven optimal: the exact search stopped at its limit (--time-limit {} s); this is the best cover it found",
                a.time_limit
            );
        }
        None => {}
    }
    let _ = writeln!(
        o,
        "observer dimension per agent (n = {}): max {} / mean {:.2} / min {}; traditional {}",
        a.n, stats.max_dim, stats.mean_dim, stats.min_dim, stats.traditional_dim
    );
    if let cover_solver::CoverObjective::Budget(states) = a.objective {
        if stats.max_dim <= states {
            let _ = writeln!(
                o,
                "budget {states} states per agent: kept (worst agent {})",
                stats.max_dim
            );
        } else {
            let why = if a.n * lb.improved_max > states {
                format!(
                    "no cover can keep it: the lower bound of the worst agent is {}",
                    a.n * lb.improved_max
                )
            } else {
                "none found; the bounds do not say whether one exists".to_string()
            };
            eprintln!(
                "warning: budget {states} states per agent NOT kept: the worst agent of the best cover found needs {} ({why})",
                stats.max_dim
            );
        }
    }
    let _ = writeln!(
        o,
        "reduction against traditional: max {}, mean {}",
        pct(stats.max_reduction_pct),
        pct(stats.mean_reduction_pct)
    );
    let _ = writeln!(
        o,
        "lower bound n*|N_i+{{i}}|: max {} / mean {:.2}; total states {} vs bound {} (+{:.1} %); {} of {} agents at their bound",
        stats.lower_bound_max_dim,
        stats.lower_bound_mean_dim,
        stats.total_states,
        a.n * stats.lower_bound_sum,
        stats.lower_bound_gap_pct,
        stats.nodes_at_lower_bound,
        n_nodes
    );
    let _ = writeln!(
        o,
        "improved lower bound (paths leaving N_i+{{i}}): max {} / total {}; messages per observer step {}",
        a.n * lb.improved_max,
        a.n * lb.improved_sum,
        cost.messages
    );
    if let Some(r) = &pruned {
        let _ = writeln!(
            o,
            "prune: deleted {} sets and {} set memberships",
            r.sets_deleted, r.nodes_deleted
        );
    }
    let (dn, ds) = moves.iter().fold((0, 0), |(a, b), m| match m {
        cover_solver::ParetoMove::DeleteNode { .. } => (a + 1, b),
        cover_solver::ParetoMove::DeleteSet { .. } => (a, b + 1),
    });
    let _ = writeln!(
        o,
        "valid: {}; improving Pareto moves: {} ({} node deletions, {} set deletions){}",
        if violations.is_empty() { "yes" } else { "NO" },
        moves.len(),
        dn,
        ds,
        if moves.is_empty() || a.prune {
            ""
        } else {
            " (use --prune to apply them)"
        }
    );
    let _ = writeln!(
        o,
        "merge limit {}: {}",
        a.merge_limit,
        if hits.is_empty() {
            "never hit".to_string()
        } else {
            format!(
                "hit at {} node(s): {:?}",
                hits.len(),
                &hits[..hits.len().min(10)]
            )
        }
    );
    let _ = writeln!(
        o,
        "time: read {:.1} ms, solve {:.1} ms, total {:.1} ms",
        t_read.as_secs_f64() * 1e3,
        t_solve.as_secs_f64() * 1e3,
        t0.elapsed().as_secs_f64() * 1e3
    );
    for v in violations.iter().take(20) {
        let _ = writeln!(o, "  violation: {v}");
    }
    if !violations.is_empty() {
        return Err(CliError::input(format!(
            "the cover is not valid ({} violations)",
            violations.len()
        )));
    }
    Ok(ExitCode::SUCCESS)
}
