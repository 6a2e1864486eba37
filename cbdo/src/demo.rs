//! `cbdo demo`: the paper's example end to end.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::Args;
use closed_loop::integrate::{Bdf, Integrator, Method, Reporting};
use closed_loop::output::{write_observer_error_csv, write_trajectory_csv};
use closed_loop::plot::{
    dimension_summary, dimensions, log_lines, performance, trajectories, Curve, TrajectoryPanel,
};
use closed_loop::scenario::{example_on, random_x0, CoverKind, Run, Scenario};
use closed_loop::simulate::Status;
use cover_graph::{random_grid, rewire_communication, similarity, CommNetwork, PhysicalNetwork};
use cover_solver::{
    CoverProblem, CoverStats, CoverStrategy, PairMerge, PaperGreedy, PaperGreedySettings,
};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde_json::json;

use super::output::Staging;
use super::CliError;

const THETAS: [f64; 7] = [2.0, 3.0, 5.0, 7.0, 9.0, 12.0, 15.0];
const PAPER: (usize, f64, usize) = (20, 10.81, 4);

/// Run the paper's microgrid example end to end (MODEL.md §7).
///
/// Generates a connected microgrid-like physical network of --nodes nodes
/// and a communication network at --similarity (seeded), computes the
/// cover (before and after merging) and compares its dimensions with the
/// paper's figures, designs the observers and the decoupling controller,
/// runs the theta sweep 2, 3, 5, 7, 9, 12, 15 over 6 random initial states
/// (in parallel, with a progress bar), runs the traditional full-order
/// observer as baseline, and writes into --out: CSV trajectories and
/// observer errors, a JSON summary and eight SVG plots (closed_loop.svg:
/// x_c and x_r for theta = 2, 7, 15; paper_trajectories.svg and
/// dimension_summary.svg: the paper's trajectory and dimension figures as
/// it draws them; convergence.svg and deviation.svg:
/// |x_r|, |x_c| and |x_r - x_c| on a log scale, the paper's steady-state
/// view; observer_error.svg: the observer error
/// norm over time for the same runs, log scale; performance.svg: I_xr -
/// I_xc against theta; dimensions.svg: per-agent observer dimension).
///
/// Example:
///
///   cbdo demo --nodes 47 --similarity 0.85 --seed 1 --out out
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Number of microgrids, in [1, 10^7].
    #[arg(long, default_value_t = 47, value_parser = super::ranges::nodes)]
    nodes: usize,
    /// Network similarity S_pc of the communication network, in [0, 1].
    #[arg(long, default_value_t = 0.85, value_parser = super::ranges::fraction, allow_negative_numbers = true)]
    similarity: f64,
    /// Seed of the networks and of the system parameters.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Mean degree of the physical network, in [2, 22] (the paper's two
    /// networks have 59 edges on 47 nodes: 2.5).
    #[arg(long, default_value_t = 2.5, value_parser = mean_degree, allow_negative_numbers = true)]
    mean_degree: f64,
    /// Random initial states per theta.
    #[arg(long, default_value_t = 6)]
    initial_states: usize,
    /// Output folder.
    #[arg(long, value_name = "DIR", default_value = "out")]
    out: PathBuf,
    /// Skip the traditional-observer baseline.
    #[arg(long)]
    no_baseline: bool,
    /// Integrator of every run, as `cbdo simulate --method`: exp (the
    /// exponential spans on the linear pieces, the BDF between them) or
    /// bdf.
    #[arg(long, default_value = "exp", value_parser = ["exp", "bdf"])]
    method: String,
    /// Also write PNG versions of the plots.
    #[arg(long)]
    png: bool,
}

fn mean_degree(s: &str) -> Result<f64, String> {
    let v = super::ranges::bounded_positive(s)?;
    if (2.0..=22.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("must be in [2, 22], got {v}"))
    }
}

fn status_str(r: &Run) -> String {
    match r.distributed.status {
        Status::Completed => "completed".into(),
        Status::Diverged { t, .. } => format!("diverged at t = {t:.3} s"),
    }
}

/// One run of the sweep: theta's index, the initial state's, the run and
/// its wall time in seconds.
type SweepRun = (usize, usize, Run, f64);

pub fn run(a: DemoArgs) -> Result<ExitCode, CliError> {
    if a.nodes < 3 {
        return Err(CliError::input("--nodes must be at least 3"));
    }
    if !(0.0..=1.0).contains(&a.similarity) {
        return Err(CliError::input("--similarity must be between 0 and 1"));
    }
    if a.initial_states == 0 {
        return Err(CliError::input("--initial-states must be at least 1"));
    }
    let t_all = Instant::now();
    let mut files = Staging::in_dir(&a.out)?;
    let net = Networks::make(&a, &mut files)?;
    let problem = CoverProblem::new(&net.phys, &net.comm).map_err(CliError::numerical)?;
    let sc: Scenario = example_on(net.phys.clone(), net.comm.clone(), CoverKind::Paper, a.seed)
        .map_err(CliError::numerical)?;
    let covers = Covers::solve(&problem, &sc)?;
    covers.print(&a, &net, sc.sys.n());
    let d = Bdf::default();
    let method =
        Method::parse(&a.method, d.rtol, d.atol, 0.0).expect("clap admits only the known methods");
    let integ = method.integrator();
    let (runs, sweep_s) = sweep(&a, &sc, integ)?;
    files.write(a.out.join("sweep.csv"), sweep_csv(&runs))?;
    let table = SweepTable::new(&runs, &sc)?;
    let figures = Figures::new(&runs);
    figures.write_csv(&mut files, &a.out, sc.sys.n())?;
    let exts: &[&str] = if a.png { &["svg", "png"] } else { &["svg"] };
    for ext in exts {
        figures.draw(&mut files, &a, &sc, &covers, &table, &net, ext)?;
    }
    let baseline = if a.no_baseline {
        None
    } else {
        Some(baseline(&a, &net, integ, &runs)?)
    };
    say!();
    table.print();
    let base_json = baseline.as_ref().map_or(json!(null), Baseline::report);
    let summary = json!({
        "nodes": a.nodes, "similarity": net.spc, "seed": a.seed, "mean_degree": a.mean_degree,
        "physical_edges": net.pe.edges.len(), "comm_edges": net.ce.edges.len(),
        "cover": covers.json(sc.sys.n() * a.nodes),
        "sweep": table.rows, "theta_min": table.theta_min, "sweep_time_s": sweep_s,
        "baseline_theta15": base_json,
        "total_time_s": t_all.elapsed().as_secs_f64(),
    });
    files.write(
        a.out.join("summary.json"),
        serde_json::to_string_pretty(&summary).map_err(CliError::numerical)?,
    )?;
    write_report(&mut files, &a, &net, &sc, &summary)?;
    files.commit()?;
    say!(
        "sweep: {} runs in {:.2} s; total {:.2} s; wrote {}/{{summary.json, report.html, sweep.csv, trajectory_theta*.csv, observer_error_theta*.csv, centralized.csv, closed_loop.svg, paper_trajectories.svg, convergence.svg, deviation.svg, observer_error.svg, performance.svg, dimensions.svg, dimension_summary.svg}}",
        runs.len(),
        sweep_s,
        t_all.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The demo's two networks (MODEL.md §1), as generated and as written.
struct Networks {
    pe: cover_graph::EdgeList,
    ce: cover_graph::EdgeList,
    phys: PhysicalNetwork,
    comm: CommNetwork,
    spc: f64,
}

impl Networks {
    /// A microgrid-like physical network of `--nodes` nodes and mean degree
    /// `--mean-degree`, and a communication network at `--similarity`
    /// (seeded), written to `physical.csv` and `comm.csv`.
    fn make(a: &DemoArgs, files: &mut Staging) -> Result<Self, CliError> {
        let pe = random_grid(a.nodes, a.mean_degree, a.seed);
        let ce = rewire_communication(a.nodes, &pe, a.similarity, a.seed.wrapping_add(7));
        let phys = PhysicalNetwork::from_edges(a.nodes, &pe, false).map_err(CliError::input)?;
        let comm = CommNetwork::from_edges(a.nodes, &ce).map_err(CliError::input)?;
        let pp = a.out.join("physical.csv");
        pe.write(files.stage(pp.clone()), &["cbdo demo: physical network"])
            .map_err(|e| Staging::failed(&pp, e))?;
        let cp = a.out.join("comm.csv");
        ce.write(
            files.stage(cp.clone()),
            &["cbdo demo: communication network"],
        )
        .map_err(|e| Staging::failed(&cp, e))?;
        let spc = similarity(&phys, &comm);
        Ok(Networks {
            pe,
            ce,
            phys,
            comm,
            spc,
        })
    }
}

/// The covers the demo compares: the paper's after phase 1 and after
/// merging (the scenario's), and this library's pair-merge.
struct Covers {
    phase1: cover_solver::CoverSolution,
    pair_merge: cover_solver::CoverSolution,
    s1: CoverStats,
    s2: CoverStats,
    s3: CoverStats,
}

impl Covers {
    fn solve(problem: &CoverProblem<'_>, sc: &Scenario) -> Result<Self, CliError> {
        let n = sc.sys.n();
        let phase1 = PaperGreedy::new(PaperGreedySettings {
            phase1_only: true,
            ..Default::default()
        })
        .solve(problem)
        .map_err(CliError::numerical)?;
        // this library's better cover, for comparison (the sweep uses the paper's)
        let pair_merge = PairMerge::default()
            .solve(problem)
            .map_err(CliError::numerical)?;
        Ok(Covers {
            s1: CoverStats::new(problem, &phase1.cover, n),
            s2: CoverStats::new(problem, &sc.cover, n),
            s3: CoverStats::new(problem, &pair_merge.cover, n),
            phase1,
            pair_merge,
        })
    }

    /// The network and the dimension table, beside the paper's.
    fn print(&self, a: &DemoArgs, net: &Networks, n: usize) {
        let (s1, s2, s3) = (&self.s1, &self.s2, &self.s3);
        say!(
            "network: {} microgrids, {} physical and {} communication edges, S_pc = {:.4}",
            a.nodes,
            net.phys.edge_count(),
            net.comm.edge_count(),
            net.spc
        );
        say!(
            "observer dimension per agent   max    mean    min   (traditional {})",
            n * a.nodes
        );
        say!(
            "  after phase 1              {:>5} {:>7.2} {:>6}",
            s1.max_dim,
            s1.mean_dim,
            s1.min_dim
        );
        say!(
            "  after merging              {:>5} {:>7.2} {:>6}",
            s2.max_dim,
            s2.mean_dim,
            s2.min_dim
        );
        say!(
            "  pair-merge (this library)   {:>5} {:>7.2} {:>6}   (cbdo cover --strategy pair-merge; the sweep uses the paper's)",
            s3.max_dim, s3.mean_dim, s3.min_dim
        );
        say!(
            "  paper (its 47-node network) {:>4} {:>7.2} {:>6}   (our network differs: the paper's graph is only in a figure)",
            PAPER.0, PAPER.1, PAPER.2
        );
    }

    /// The summary's `cover` object.
    fn json(&self, traditional: usize) -> serde_json::Value {
        let (s1, s2, s3) = (&self.s1, &self.s2, &self.s3);
        json!({"phase1": {"max": s1.max_dim, "mean": s1.mean_dim, "min": s1.min_dim, "sets": s1.sets_count},
              "merged": {"max": s2.max_dim, "mean": s2.mean_dim, "min": s2.min_dim, "sets": s2.sets_count},
              "pair_merge": {"max": s3.max_dim, "mean": s3.mean_dim, "min": s3.min_dim, "sets": s3.sets_count},
              "traditional": traditional, "paper": {"max": PAPER.0, "mean": PAPER.1, "min": PAPER.2}})
    }
}

/// The theta sweep over `--initial-states` random `x(0)`, in parallel with
/// a progress bar: the runs in job order and the sweep's wall time.
fn sweep(
    a: &DemoArgs,
    sc: &Scenario,
    integ: &dyn Integrator,
) -> Result<(Vec<SweepRun>, f64), CliError> {
    let n = sc.sys.n();
    let jobs: Vec<(usize, usize)> = (0..THETAS.len())
        .flat_map(|t| (0..a.initial_states).map(move |s| (t, s)))
        .collect();
    let pb = ProgressBar::new(jobs.len() as u64);
    pb.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} runs {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_prefix("theta sweep");
    let t_sweep = Instant::now();
    let results: Vec<Result<SweepRun, String>> = jobs
        .par_iter()
        .map(|&(ti, si)| {
            let mut s = sc.clone();
            s.x0 = random_x0(n * a.nodes, 1000 + si as u64);
            let t0 = Instant::now();
            let r = s
                .run(THETAS[ti], integ, 201)
                .map_err(|e| format!("theta = {}: {e}", THETAS[ti]))?;
            pb.inc(1);
            Ok((ti, si, r, t0.elapsed().as_secs_f64()))
        })
        .collect();
    pb.finish_and_clear();
    let sweep_s = t_sweep.elapsed().as_secs_f64();
    let mut runs = Vec::new();
    for r in results {
        runs.push(r.map_err(CliError::numerical)?);
    }
    Ok((runs, sweep_s))
}

/// `sweep.csv`: one row per run.
fn sweep_csv(runs: &[SweepRun]) -> String {
    let mut csv = String::from(
        "theta,initial_state,status,t_stop,I_xr,I_xc,gap,observer_error_final,steps,time_ms\n",
    );
    for (ti, si, r, el) in runs {
        csv.push_str(&format!(
            "{},{},{},{},{:e},{:e},{:e},{:e},{},{:.3}\n",
            THETAS[*ti],
            si,
            if r.distributed.status == Status::Completed {
                "completed"
            } else {
                "diverged"
            },
            r.distributed.t_stop,
            r.distributed.i_x,
            r.centralized.i_x,
            r.gap(),
            last_error(r),
            r.distributed.stats.steps,
            el * 1e3
        ));
    }
    csv
}

/// The observer error at the end of a run.
fn last_error(r: &Run) -> f64 {
    r.distributed
        .observer_error
        .last()
        .copied()
        .unwrap_or(f64::NAN)
}

/// The sweep per theta: `I_xr - I_xc` mean, min, max over the initial
/// states, the summary's rows, and Theorem 1's `theta_min`.
struct SweepTable {
    mean: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    rows: Vec<serde_json::Value>,
    theta_min: Option<f64>,
}

impl SweepTable {
    fn new(runs: &[SweepRun], sc: &Scenario) -> Result<Self, CliError> {
        let mut t = SweepTable {
            mean: vec![],
            lo: vec![],
            hi: vec![],
            rows: vec![],
            theta_min: None,
        };
        for (ti, &th) in THETAS.iter().enumerate() {
            let rs: Vec<&Run> = runs.iter().filter(|r| r.0 == ti).map(|r| &r.2).collect();
            let done: Vec<f64> = rs
                .iter()
                .filter(|r| r.distributed.status == Status::Completed)
                .map(|r| r.gap())
                .collect();
            let diverged = rs.len() - done.len();
            let m = if done.is_empty() {
                f64::NAN
            } else {
                done.iter().sum::<f64>() / done.len() as f64
            };
            let mn = done.iter().copied().fold(f64::INFINITY, f64::min);
            let mx = done.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let err: f64 = rs.iter().map(|r| last_error(r)).fold(0.0, f64::max);
            let ss = steady_state_error(rs[0]);
            t.mean.push(m);
            t.lo.push(if mn.is_finite() { mn } else { f64::NAN });
            t.hi.push(if mx.is_finite() { mx } else { f64::NAN });
            let bound = sc.theorem1(th, None).map_err(CliError::numerical)?;
            let finite = |v: Option<f64>| v.filter(|x| x.is_finite());
            t.theta_min = finite(bound.theta_min);
            t.rows.push(json!({"theta": th, "runs": rs.len(), "diverged": diverged, "gap_mean": m, "gap_min": mn, "gap_max": mx,
                "observer_error_final_max": err, "steady_state_error": ss,
                "gamma_min": finite(bound.gamma_min), "gamma_margin": finite(bound.gamma_margin)}));
        }
        Ok(t)
    }

    /// The sweep's table and Theorem 1's line.
    fn print(&self) {
        say!("theta  runs  diverged   I_xr-I_xc mean [min, max]          max observer error at 10 s   max |x_r - x_c| at 10 s");
        for row in &self.rows {
            say!(
                "{:>5}  {:>4}  {:>8}   {:>11.4e} [{:>11.4e}, {:>11.4e}]   {:>12.3e}                 {:>10.3e}",
                row["theta"].as_f64().unwrap_or(f64::NAN),
                row["runs"],
                row["diverged"],
                row["gap_mean"].as_f64().unwrap_or(f64::NAN),
                row["gap_min"].as_f64().unwrap_or(f64::NAN),
                row["gap_max"].as_f64().unwrap_or(f64::NAN),
                row["observer_error_final_max"].as_f64().unwrap_or(f64::NAN),
                row["steady_state_error"].as_f64().unwrap_or(f64::NAN),
            );
        }
        let converged: Vec<String> = self
            .rows
            .iter()
            .filter(|r| r["diverged"].as_u64() == Some(0))
            .map(|r| r["theta"].to_string())
            .collect();
        say!(
            "Theorem 1's condition (sufficient, not necessary) first holds at theta_min = {}; every run converged at theta = {}",
            self.theta_min.map_or("none up to 1e8".to_string(), |t| format!("{t:.4e}")),
            if converged.is_empty() { "none".to_string() } else { converged.join(", ") }
        );
    }
}

/// `max_k |x_r - x_c|` at `t_end` (NaN for a diverged run).
fn steady_state_error(r: &Run) -> f64 {
    if r.distributed.status != Status::Completed {
        return f64::NAN;
    }
    match (r.distributed.plant.last(), r.centralized.plant.last()) {
        (Some(xr), Some(xc)) => xr
            .iter()
            .zip(xc)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max),
        _ => f64::NAN,
    }
}

/// The 2-norm of each state of a trajectory.
fn norms(x: &[Vec<f64>]) -> Vec<f64> {
    x.iter()
        .map(|v| v.iter().map(|a| a * a).sum::<f64>().sqrt())
        .collect()
}

/// What the figures draw, from the first initial state's runs at theta =
/// 2, 7, 15.
struct Figures<'r> {
    /// the runs at 2, 7, 15 (those there are)
    picked: Vec<(f64, &'r Run)>,
    panels: Vec<TrajectoryPanel<'r>>,
    error_curves: Vec<Curve>,
    /// `|x_c|`, then `|x_r|` per theta: the paper's steady-state view (a
    /// linear axis cannot show the 1e-5 the loop reaches)
    norm_curves: Vec<Curve>,
    /// `|x_r - x_c|` per theta
    gap_curves: Vec<Curve>,
}

impl<'r> Figures<'r> {
    fn new(runs: &'r [SweepRun]) -> Self {
        let pick = |th: f64| {
            runs.iter()
                .find(|r| THETAS[r.0].to_bits() == th.to_bits() && r.1 == 0)
                .map(|r| &r.2)
        };
        let picked: Vec<(f64, &Run)> = [2.0, 7.0, 15.0]
            .into_iter()
            .filter_map(|th| pick(th).map(|r| (th, r)))
            .collect();
        let mut f = Figures {
            picked,
            panels: Vec::new(),
            error_curves: Vec::new(),
            norm_curves: Vec::new(),
            gap_curves: Vec::new(),
        };
        if let Some(r) = f.at(15.0) {
            let c = &r.centralized;
            f.norm_curves.push(Curve::solid(
                "centralized |x_c|",
                &c.times,
                &norms(&c.plant),
            ));
        }
        for &(th, r) in &f.picked {
            let (d, c) = (&r.distributed, &r.centralized);
            f.norm_curves.push(Curve {
                dashed: true,
                ..Curve::solid(format!("|x_r|, theta = {th}"), &d.times, &norms(&d.plant))
            });
            let shared = d.plant.len().min(c.plant.len());
            let diff: Vec<Vec<f64>> = (0..shared)
                .map(|k| {
                    d.plant[k]
                        .iter()
                        .zip(&c.plant[k])
                        .map(|(a, b)| a - b)
                        .collect()
                })
                .collect();
            // from the first sample on: at t = 0 both are x(0)
            f.gap_curves.push(Curve::solid(
                format!("theta = {th}"),
                &d.times[1.min(shared)..shared],
                &norms(&diff)[1.min(shared)..],
            ));
        }
        for &(th, r) in &f.picked {
            let d = &r.distributed;
            f.error_curves.push(Curve::solid(
                format!("theta = {th}"),
                &d.times,
                &d.observer_error,
            ));
            f.panels.push(TrajectoryPanel {
                title: format!(
                    "theta = {th}: {} (solid: centralized x_c, dashed: distributed x_r)",
                    status_str(r)
                ),
                t_r: &r.distributed.times,
                x_r: &r.distributed.plant,
                t_c: &r.centralized.times,
                x_c: &r.centralized.plant,
            });
        }
        f
    }

    fn at(&self, th: f64) -> Option<&'r Run> {
        self.picked
            .iter()
            .find(|p| p.0.to_bits() == th.to_bits())
            .map(|p| p.1)
    }

    /// `trajectory_theta*.csv`, `observer_error_theta*.csv` and (the
    /// centralized run is the same for every theta: same `x(0)`)
    /// `centralized.csv`.
    fn write_csv(
        &self,
        files: &mut Staging,
        out: &std::path::Path,
        n: usize,
    ) -> Result<(), CliError> {
        for &(th, r) in &self.picked {
            let d = &r.distributed;
            let path = out.join(format!("trajectory_theta{th}.csv"));
            write_trajectory_csv(&files.stage(path.clone()), n, &d.times, &d.plant)
                .map_err(|e| Staging::failed(&path, e))?;
            let path = out.join(format!("observer_error_theta{th}.csv"));
            write_observer_error_csv(&files.stage(path.clone()), &d.times, &d.observer_error)
                .map_err(|e| Staging::failed(&path, e))?;
            if th.to_bits() == 15f64.to_bits() {
                let pc = out.join("centralized.csv");
                write_trajectory_csv(
                    &files.stage(pc.clone()),
                    n,
                    &r.centralized.times,
                    &r.centralized.plant,
                )
                .map_err(|e| Staging::failed(&pc, e))?;
            }
        }
        Ok(())
    }

    /// Every figure, in format `ext`.
    #[allow(clippy::too_many_arguments)]
    fn draw(
        &self,
        files: &mut Staging,
        a: &DemoArgs,
        sc: &Scenario,
        covers: &Covers,
        table: &SweepTable,
        net: &Networks,
        ext: &str,
    ) -> Result<(), CliError> {
        let n = sc.sys.n();
        let path = |name: &str| a.out.join(format!("{name}.{ext}"));
        let comps: Vec<(usize, String)> = [0usize, a.nodes / 2, a.nodes - 1]
            .iter()
            .flat_map(|&i| {
                [
                    (i * n, format!("delta_{i}")),
                    (i * n + 1, format!("omega_{i}")),
                ]
            })
            .collect();
        trajectories(
            &files.stage(path("closed_loop")),
            &self.panels,
            &comps,
            sc.t_end,
        )
        .map_err(CliError::input)?;
        // the paper's layout: x_c alone, then x_r against x_c at theta =
        // 15, 7, 2
        if let Some(r) = self.at(15.0) {
            let c = &r.centralized;
            let mut paper = vec![TrajectoryPanel {
                title: "centralized law x_c".into(),
                t_r: &[],
                x_r: &[],
                t_c: &c.times,
                x_c: &c.plant,
            }];
            paper.extend(self.panels.iter().rev().cloned());
            trajectories(
                &files.stage(path("paper_trajectories")),
                &paper,
                &comps,
                sc.t_end,
            )
            .map_err(CliError::input)?;
        }
        let stat = |c: &CoverStats| [c.max_dim as f64, c.mean_dim, c.min_dim as f64];
        let trad = (n * a.nodes) as f64;
        dimension_summary(
            &files.stage(path("dimension_summary")),
            &[
                ("traditional".into(), [trad; 3]),
                ("before merging".into(), stat(&covers.s1)),
                ("after merging".into(), stat(&covers.s2)),
            ],
            &format!(
                "Observer dimension per agent, {} microgrids (n = {n})",
                a.nodes
            ),
        )
        .map_err(CliError::input)?;
        performance(
            &files.stage(path("performance")),
            THETAS.as_slice(),
            &table.mean,
            &table.lo,
            &table.hi,
            &format!(
                "I_xr - I_xc against theta ({} initial states, {} microgrids)",
                a.initial_states, a.nodes
            ),
        )
        .map_err(CliError::input)?;
        let logs = [
            (
                "observer_error",
                &self.error_curves,
                format!(
                    "Observer error ||x^ - x|| (all estimates), {} microgrids, first initial state",
                    a.nodes
                ),
                "error norm (2-norm)",
            ),
            (
                "convergence",
                &self.norm_curves,
                format!(
                    "|x_r(t)| and |x_c(t)|, {} microgrids, first initial state",
                    a.nodes
                ),
                "state norm (2-norm)",
            ),
            (
                "deviation",
                &self.gap_curves,
                format!(
                    "|x_r(t) - x_c(t)|: distributed against centralized, {} microgrids",
                    a.nodes
                ),
                "deviation (2-norm)",
            ),
        ];
        for (name, curves, title, y) in logs {
            log_lines(&files.stage(path(name)), curves, &title, "time t [s]", y)
                .map_err(CliError::input)?;
        }
        let dim = |d: &[usize]| d.iter().map(|d| n * d).collect::<Vec<usize>>();
        let bars = [
            ("traditional".into(), vec![n * a.nodes; a.nodes]),
            (
                "cover, after phase 1".into(),
                dim(covers.phase1.cover.d_all()),
            ),
            ("cover, after merging".into(), dim(sc.cover.d_all())),
            (
                "pair-merge cover".into(),
                dim(covers.pair_merge.cover.d_all()),
            ),
        ];
        dimensions(
            &files.stage(path("dimensions")),
            &bars,
            &format!(
                "Observer dimension per agent ({} microgrids, S_pc = {:.2})",
                a.nodes, net.spc
            ),
        )
        .map_err(CliError::input)
    }
}

/// The traditional observer at theta = 15 beside the cover-based run of
/// the first initial state.
struct Baseline {
    full: Run,
    seconds: f64,
    /// the cover-based run: states, seconds, gap
    cover: Option<(usize, f64, f64)>,
}

impl Baseline {
    /// Says how the two compare; the summary's `baseline_theta15`.
    fn report(&self) -> serde_json::Value {
        let (rf, tf) = (&self.full, self.seconds);
        let Some((dim_c, tc, gap_c)) = self.cover else {
            return json!(null);
        };
        say!(
            "traditional observer (theta = 15): {} states, {:.1} ms, I_xr - I_xc = {:.4e}; cover-based: {} states ({:.1}x fewer), {:.1} ms ({:.1}x faster), I_xr - I_xc = {:.4e}",
            rf.dim,
            tf * 1e3,
            rf.gap(),
            dim_c,
            rf.dim as f64 / dim_c as f64,
            tc * 1e3,
            tf / tc,
            gap_c
        );
        json!({"states": rf.dim, "time_s": tf, "gap": rf.gap(), "status": status_str(rf),
            "cover_states": dim_c, "cover_time_s": tc, "cover_gap": gap_c})
    }
}

/// Runs the traditional observer (one set of all nodes) at theta = 15,
/// with its progress in simulated time (it grows with N^2: 180,600 states
/// and about 14 s at 300 nodes).
fn baseline(
    a: &DemoArgs,
    net: &Networks,
    integ: &dyn Integrator,
    runs: &[SweepRun],
) -> Result<Baseline, CliError> {
    let full = example_on(net.phys.clone(), net.comm.clone(), CoverKind::Full, a.seed)
        .map_err(CliError::numerical)?;
    let states = closed_loop::assembly::state_count(&full.sys, &full.cover);
    let pb = super::time_bar(
        full.t_end,
        format!("traditional observer, {states} states (--no-baseline skips it)"),
    );
    let report = |t: f64| {
        super::report_time(&pb, t);
        closed_loop::integrate::Flow::Continue
    };
    let reporting = Reporting {
        inner: integ,
        report: &report,
    };
    let t0 = Instant::now();
    let rf = full.run(15.0, &reporting, 201);
    pb.finish_and_clear();
    let rf = rf.map_err(CliError::numerical)?;
    let seconds = t0.elapsed().as_secs_f64();
    let cover = runs
        .iter()
        .find(|r| THETAS[r.0].to_bits() == 15f64.to_bits() && r.1 == 0)
        .map(|r| (r.2.dim, r.3, r.2.gap()));
    Ok(Baseline {
        full: rf,
        seconds,
        cover,
    })
}

/// `report.html`: the networks and the cover, every figure, the summary.
fn write_report(
    files: &mut Staging,
    a: &DemoArgs,
    net: &Networks,
    sc: &Scenario,
    summary: &serde_json::Value,
) -> Result<(), CliError> {
    let network =
        super::report::network_figure(a.nodes, &net.pe.edges, &net.ce.edges, sc.cover.sets(), None);
    let fig = |name: &str| a.out.join(format!("{name}.svg"));
    let (cv, dv) = (fig("convergence"), fig("deviation"));
    let (pt, ds) = (fig("paper_trajectories"), fig("dimension_summary"));
    let (cl, pf, oe, dm) = (
        fig("closed_loop"),
        fig("performance"),
        fig("observer_error"),
        fig("dimensions"),
    );
    super::report::write(
        files,
        &a.out,
        format!("cbdo demo: the paper's example on {} microgrids", a.nodes),
        summary,
        network.into_iter().collect(),
        &[
            ("The plant under the centralized law x_c and the distributed law x_r at theta = 2, 7, 15", &cl),
            ("As the paper draws it: x_c alone, then x_r against x_c at theta = 15, 7, 2", &pt),
            ("|x_r| and |x_c| over time (log scale): both decay to the -1 pole's e^-t", &cv),
            ("|x_r - x_c| over time at theta = 2, 7, 15 (log scale)", &dv),
            ("The observer error over time at theta = 2, 7, 15 (log scale)", &oe),
            ("I_xr - I_xc against theta (the theta sweep)", &pf),
            ("Observer dimension per agent: traditional, the paper's cover before and after merging, pair-merge", &dm),
            ("As the paper draws it: max / mean / min dimension, traditional, before and after merging", &ds),
        ],
    )
}
