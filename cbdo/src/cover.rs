//! `cbdo cover`.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::Args;
use cover_solver::job::objective_name;
use cover_solver::{CoverJob, CoverProblem, CoverReport};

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
    #[arg(long, value_name = "OBJ", default_value = "total", value_parser = cover_solver::job::parse_objective)]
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

pub fn run(a: CoverArgs) -> Result<ExitCode, CliError> {
    let t0 = Instant::now();
    let (phys, comm) = super::read_networks(&a.physical, &a.comm, a.nodes, a.directed)?;
    let problem = CoverProblem::new(&phys, &comm).map_err(CliError::input)?;
    let t_read = t0.elapsed();
    let job = CoverJob {
        strategy: a.strategy.parse().map_err(CliError::input)?,
        objective: a.objective,
        n: a.n,
        phase1_only: a.phase1_only,
        merge_limit: a.merge_limit,
        prune: a.prune,
        restarts: a.restarts,
        seed: a.seed,
        time_limit: time_limit(a.time_limit)?,
    };
    // the starts on a progress bar (drawn only on a terminal)
    let pb = indicatif::ProgressBar::new((a.restarts as u64).saturating_add(1));
    pb.set_style(
        indicatif::ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} starts {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_prefix(a.strategy.clone());
    let report = job.run(&problem, &|k| pb.set_position(k as u64));
    pb.finish_and_clear();
    let report = report.map_err(CliError::input)?;
    if let Some(path) = &a.json {
        write_json(path, &report)?;
    }
    print_summary(
        &a,
        &report,
        (phys.edge_count(), comm.edge_count()),
        (t_read, t0),
    )?;
    let invalid = report.violations.len();
    // the process ends here: freeing the report and the networks (a tenth
    // of a second's allocations on a 25,000-node grid) would only cost time
    std::mem::forget((report, phys, comm));
    if invalid > 0 {
        return Err(CliError::input(format!(
            "the cover is not valid ({invalid} violations)"
        )));
    }
    Ok(ExitCode::SUCCESS)
}

/// `--time-limit` as a duration: positive and finite.
fn time_limit(seconds: f64) -> Result<std::time::Duration, CliError> {
    // try_from_secs_f64 refuses negative, non-finite and overflowing values
    std::time::Duration::try_from_secs_f64(seconds)
        .ok()
        .filter(|d| !d.is_zero())
        .ok_or_else(|| {
            CliError::input(format!(
                "--time-limit must be a positive number of seconds (at most about 1.8e19), got {}",
                if seconds.abs() < 1e9 {
                    seconds.to_string()
                } else {
                    format!("{seconds:e}")
                }
            ))
        })
}

/// `--json`: the report, written whole or not at all.
fn write_json(path: &std::path::Path, report: &CoverReport) -> Result<(), CliError> {
    let mut files = Staging::files();
    let tmp = files.stage(path.to_path_buf());
    // the whole text first, then one write: on a 25,000-node grid (450 kB)
    // 1.3 ms, against 2.9 ms through an 8 kB buffer's many writes
    let text = serde_json::to_vec(report).map_err(|e| Staging::failed(path, e))?;
    std::fs::write(&tmp, text).map_err(|e| Staging::failed(path, e))?;
    files.commit()
}

/// The summary on standard output.
fn print_summary(
    a: &CoverArgs,
    r: &CoverReport,
    (phys_edges, comm_edges): (usize, usize),
    (t_read, t0): (std::time::Duration, Instant),
) -> Result<(), CliError> {
    let n_nodes = r.nodes;
    let (stats, lb, moves, proven) = (&r.stats, &r.bounds, &r.pareto_moves, r.proven_optimal);
    let (pruned, violations, sim) = (&r.pruned, &r.violations, r.similarity);
    let hits = &r.merge_limit_hit;
    let strategy_name = &r.strategy;
    let t_solve = r.solve_time;
    let out = std::io::stdout();
    let mut o = out.lock();
    let pct = |x: f64| format!("{:+.2} %", x);
    let _ = writeln!(
        o,
        "networks: {} nodes; physical {} edges{}; communication {} edges; S_pc = {:.4}",
        n_nodes,
        phys_edges,
        if a.directed { " (directed)" } else { "" },
        comm_edges,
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
        r.messages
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
    Ok(())
}
