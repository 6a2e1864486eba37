//! `cbdo simulate`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::Args;
use closed_loop::design_file::Design;
use closed_loop::integrate::{Method, Reporting};
use closed_loop::output::{summary_json, write_observer_error_csv, write_trajectory_csv};
use closed_loop::plot::{log_lines, trajectories, Curve, TrajectoryPanel};
use closed_loop::scenario::{run_centralized, run_distributed, Run};
use closed_loop::simulate::{SimulationResult, Status};

use super::output::Staging;
use super::CliError;

/// Simulate a design file (MODEL.md §8) and write its outputs.
///
/// Runs the cover-based closed loop (plant plus every estimate, saturated
/// truncated control) and the centralized reference u = K x from the same
/// x(0), with a variable-order BDF (error control, sparse Newton solves).
/// Writes DIR/trajectory.csv (the plant under the distributed law at
/// --samples equally spaced times), DIR/observer_error.csv (the norm of all
/// estimate errors at the same times), DIR/summary.json (status, t_stop,
/// I_xr, I_xc, observer_error_final, integrator statistics; with adaptive
/// coupling, MODEL.md §4a, the final gains' max and mean) and two plots:
/// DIR/trajectory.svg (x_r against x_c where they differ most) and
/// DIR/observer_error.svg (log scale). A run whose
/// state exceeds 1e6 in magnitude is stopped there: outputs are written up
/// to t_stop and the program exits with code 3. On a terminal a progress
/// bar shows the simulated time reached.
///
/// Example:
///
///   cbdo simulate design.json --out run1
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// The design file.
    design: PathBuf,
    /// Output folder.
    #[arg(long, value_name = "DIR", default_value = "out")]
    out: PathBuf,
    /// Samples of the trajectory, from 0 to t_end inclusive, in [2, 10^7].
    #[arg(long, default_value_t = 201, value_parser = super::ranges::samples)]
    samples: usize,
    /// Samples the plots are drawn from, at least (the requested ones among
    /// them), within 64 MB of recorded plant values; in [2, 10^7].
    ///
    /// Each is a dense output of every closed-loop state and its observer
    /// error, recorded during the run: on large loops they cost as much as
    /// the integration (1,000 nodes: 3,801 samples, half the run's work).
    /// For speed, or to time the integration alone, set it to --samples:
    /// the CSV files and summary.json keep their meaning, the plots are
    /// drawn from the requested samples only.
    #[arg(long, value_name = "N", default_value_t = PLOT_POINTS, value_parser = super::ranges::samples)]
    plot_points: usize,
    /// Refuse a run estimated to need more than this many MB (default: the
    /// memory available now).
    #[arg(long, value_name = "MB", value_parser = super::ranges::positive, allow_negative_numbers = true)]
    max_memory: Option<f64>,
    /// Relative tolerance of the BDF and of the exponential spans.
    ///
    /// It bounds the local error of each step. Over a long smooth decay
    /// those errors add up: on the paper's example at 1e-8 the plant
    /// state's error at 3 s is about 2e-7 of the state there (1e-8 of the
    /// run's largest state). For relative accuracy late in the run,
    /// tighten both tolerances: `--rtol 1e-10 --atol 1e-12` gives about
    /// 2e-9 there, for two to three times the time.
    ///
    /// In (0, 1).
    #[arg(long, default_value = "1e-8", value_parser = super::ranges::tolerance, allow_negative_numbers = true)]
    rtol: f64,
    /// Absolute tolerance of the BDF and of the exponential spans, in (0, 1).
    #[arg(long, default_value = "1e-10", value_parser = super::ranges::tolerance, allow_negative_numbers = true)]
    atol: f64,
    /// Integrator: exp (the default: exact exponential spans on the long
    /// linear pieces between saturation switches, the BDF between them;
    /// 1.3-3.4 times faster than bdf from 47 nodes up over the loops of
    /// `scaling expo-sweep`, errors of I_xr within the same tolerance;
    /// on loops of a few hundred states it can be up to 1.7 times
    /// slower, a few milliseconds), bdf (the stiff BDF alone, with the
    /// same error control) or rk4 (fixed step, for validation).
    #[arg(long, default_value = "exp", value_parser = ["exp", "bdf", "rk4"])]
    method: String,
    /// Step of rk4 in seconds, in (0, 1e9] (and at most t_end).
    #[arg(long, default_value = "1e-5", value_parser = super::ranges::bounded_positive, allow_negative_numbers = true)]
    rk4_step: f64,
}

pub fn run(a: SimulateArgs) -> Result<ExitCode, CliError> {
    let design = read_design(&a)?;
    super::warn_coupling(design.coupling);
    let plant = design.sys.n() * design.sys.nodes();
    let refine = plot_refinement(a.samples, a.plot_points, plant);
    let fine = (a.samples - 1) * refine + 1;
    let states = closed_loop::assembly::state_count(&design.sys, &design.cover);
    super::check_memory(
        super::estimated_bytes(states, a.method().extra_vectors(), plant, fine),
        a.max_memory,
        &format!(
            "simulating {states} closed-loop states with {} samples",
            a.samples
        ),
    )?;
    let mut out = Staging::in_dir(&a.out)?;
    let t0 = Instant::now();
    let (run, el, network) = integrate(&a, &design, states, fine, refine, &mut out, t0)?;
    let summary = write_data(&mut out, &a, &design, &run, el)?;
    report_with(
        &mut out,
        &a.out,
        &design,
        &summary,
        "cbdo simulate",
        network,
    )?;
    out.commit()?;
    print_summary(&design, &run, &summary, &a.out, el);
    if let Status::Diverged { t, index, value } = run.distributed.status {
        eprintln!("error: the closed loop diverged at t = {t:.6} s: state #{index} reached {value:.3e} (blow-up level 1e6)");
        return Ok(ExitCode::from(3));
    }
    Ok(ExitCode::SUCCESS)
}

impl SimulateArgs {
    /// The chosen integrator (`--method`, checked by clap) at the
    /// tolerances of the options.
    fn method(&self) -> Method {
        Method::parse(&self.method, self.rtol, self.atol, self.rk4_step)
            .expect("clap admits only the known methods")
    }
}

/// The design file, and the options checked against it.
fn read_design(a: &SimulateArgs) -> Result<Design, CliError> {
    let text = std::fs::read_to_string(&a.design)
        .map_err(|e| CliError::input(format!("{}: {e}", a.design.display())))?;
    let design = Design::parse(&text)
        .map_err(|e| CliError::input(format!("{}: {e}", a.design.display())))?;
    if a.samples < 2 {
        return Err(CliError::input("--samples must be at least 2"));
    }
    if !(a.rtol > 0.0 && a.atol > 0.0 && a.rk4_step > 0.0) {
        return Err(CliError::input(
            "--rtol, --atol and --rk4-step must be positive",
        ));
    }
    Ok(design)
}

/// The distributed and the centralized run (MODEL.md §4–6) with the chosen
/// integrator, `fine` samples, and a progress bar in simulated time; the
/// seconds from `t0` to the end of both; and the network drawing.
///
/// The reference runs beside what needs the distributed run alone: its
/// CSV files and the network drawing (at 1,000 nodes the reference takes
/// about 0.1 s, the two CSV files about 40 ms, the drawing about 7 ms).
/// It runs on a worker of the thread pool, so on one thread whatever its
/// size (`closed_loop::team` makes no team there); at 10,000 nodes the
/// whole process still took 4.0-4.2 s against 4.3-5.4 s with the
/// reference on the team before the CSV files.
fn integrate(
    a: &SimulateArgs,
    design: &Design,
    states: usize,
    fine: usize,
    refine: usize,
    out: &mut Staging,
    t0: Instant,
) -> Result<(Run, f64, Option<closed_loop::report::Figure>), CliError> {
    let method = a.method();
    let integ = method.integrator();
    // progress in simulated milliseconds (drawn only on a terminal); the
    // centralized reference that follows is short and leaves the bar full
    let pb = super::time_bar(
        design.t_end,
        format!("simulating {states} closed-loop states"),
    );
    let report = |t: f64| {
        super::report_time(&pb, t);
        closed_loop::integrate::Flow::Continue
    };
    let reporting = Reporting {
        inner: integ,
        report: &report,
    };
    let distributed = run_distributed(design, &reporting, fine);
    let (distributed, dim) = distributed.map_err(|e| {
        pb.finish_and_clear();
        CliError::numerical(e)
    })?;
    let ((centralized, el), staged) = rayon::join(
        || {
            let c = run_centralized(design, integ, fine, distributed.t_stop);
            (c, t0.elapsed().as_secs_f64())
        },
        || {
            let (network, csv) = rayon::join(
                || network_figure(design),
                || write_csv(out, a, design, &distributed, refine),
            );
            csv.map(|()| network)
        },
    );
    pb.finish_and_clear();
    let centralized = centralized.map_err(CliError::numerical)?;
    let network = staged?;
    let run = Run {
        theta: f64::NAN,
        gamma: f64::NAN,
        distributed,
        centralized,
        dim,
    };
    Ok((run, el, network))
}

/// Stages the two CSV files of the distributed run.
fn write_csv(
    out: &mut Staging,
    a: &SimulateArgs,
    design: &Design,
    d: &SimulationResult,
    refine: usize,
) -> Result<(), CliError> {
    let rows = Rows::every(d, refine, a.samples, design.t_end);
    let csv = a.out.join("trajectory.csv");
    write_trajectory_csv(
        &out.stage(csv.clone()),
        design.sys.n(),
        &rows.times,
        &rows.plant,
    )
    .map_err(|e| Staging::failed(&csv, e))?;
    let ep = a.out.join("observer_error.csv");
    write_observer_error_csv(&out.stage(ep.clone()), &rows.times, &rows.observer_error)
        .map_err(|e| Staging::failed(&ep, e))
}

/// Stages `summary.json` (returned) and the plots.
fn write_data(
    out: &mut Staging,
    a: &SimulateArgs,
    design: &Design,
    run: &Run,
    el: f64,
) -> Result<serde_json::Value, CliError> {
    let summary = summary_json(run, el);
    let sp = a.out.join("summary.json");
    out.write(
        sp.clone(),
        serde_json::to_string_pretty(&summary).map_err(CliError::numerical)?,
    )?;
    plots(out, &a.out, run, design.sys.n(), design.t_end)?;
    Ok(summary)
}

/// What the run gave, on the terminal.
fn print_summary(design: &Design, run: &Run, summary: &serde_json::Value, dir: &Path, el: f64) {
    let d = &run.distributed;
    say!(
        "{} closed-loop states; {} steps ({} rejected), {} factorizations; {:.1} ms",
        run.dim,
        d.stats.steps,
        d.stats.rejected,
        d.stats.factorizations,
        el * 1e3
    );
    say!(
        "I_xr = {:.9}, I_xc = {:.9}, I_xr - I_xc = {:.4e}; observer error at t_stop = {:.3e}",
        d.i_x,
        run.centralized.i_x,
        run.gap(),
        d.observer_error.last().copied().unwrap_or(f64::NAN)
    );
    if let (Some(g), Some(a)) = (summary["adaptive_gain_max"].as_f64(), design.adaptive) {
        say!(
            "adaptive coupling (kappa = {}, g0 = {}): {} gains, at t_stop max {g:.4e}, mean {:.4e} (fixed coupling of the file: g = {:.4e})",
            a.kappa,
            a.g0,
            d.adaptive_gains.len(),
            summary["adaptive_gain_mean"].as_f64().unwrap_or(f64::NAN),
            design.coupling
        );
    }
    say!(
        "wrote {}, {}, {} and trajectory.svg, observer_error.svg, report.html",
        dir.join("trajectory.csv").display(),
        dir.join("observer_error.csv").display(),
        dir.join("summary.json").display()
    );
}

/// `DIR/report.html` of a run of `design`: the networks and the cover, the
/// two plots of [`plots`], the summary and the command.
pub(crate) fn design_report(
    out: &mut Staging,
    dir: &Path,
    design: &Design,
    summary: &serde_json::Value,
    what: &str,
) -> Result<(), CliError> {
    report_with(out, dir, design, summary, what, network_figure(design))
}

/// The drawing of the design's networks and cover sets (none beyond the
/// nodes a whole drawing shows), at the design file's `layout` if it has
/// one.
fn network_figure(design: &Design) -> Option<closed_loop::report::Figure> {
    let (physical, comm) = design.edges();
    super::report::network_figure(
        design.sys.nodes(),
        &physical,
        &comm,
        design.cover.sets(),
        design.layout.as_deref(),
    )
}

/// [`design_report`] with the network drawing made.
fn report_with(
    out: &mut Staging,
    dir: &Path,
    design: &Design,
    summary: &serde_json::Value,
    what: &str,
    network: Option<closed_loop::report::Figure>,
) -> Result<(), CliError> {
    let nodes = design.sys.nodes();
    let (tp, ep) = (dir.join("trajectory.svg"), dir.join("observer_error.svg"));
    super::report::write(
        out,
        dir,
        format!(
            "{what}: {nodes} nodes, {} closed-loop states",
            closed_loop::assembly::state_count(&design.sys, &design.cover)
        ),
        summary,
        network.into_iter().collect(),
        &[
            (
                "The plant state: distributed x_r (dashed) against centralized x_c (solid)",
                &tp,
            ),
            ("The observer error ||x^ - x|| over time (log scale)", &ep),
        ],
    )
}

/// By default the plots are drawn from at least this many samples (the
/// requested ones among them), so that a transient's peak is drawn where
/// it is and the nodes shown do not depend on `--samples`...
const PLOT_POINTS: usize = 10_001;
/// ... within this many recorded plant values (64 MB): beyond 800 plant
/// states the refinement shrinks, down to the requested samples.
const PLOT_VALUES: usize = 8_000_000;

/// The refinement `k` of the sample grid for at least `points` plotted
/// samples: the run records `(samples - 1) k + 1` equally spaced samples,
/// every `k`-th of them a requested one (the CSV files), all of them
/// drawn.
fn plot_refinement(samples: usize, points: usize, plant: usize) -> usize {
    let mut k = (points.max(2) - 1).div_ceil(samples.max(2) - 1).max(1);
    while k > 1 && plant.saturating_mul((samples - 1) * k + 1) > PLOT_VALUES {
        k -= 1;
    }
    k
}

/// The requested samples out of the refined ones.
struct Rows {
    times: Vec<f64>,
    plant: Vec<Vec<f64>>,
    observer_error: Vec<f64>,
}

impl Rows {
    /// Every `k`-th row, with the time the requested grid gives it
    /// (`t_end j / (samples - 1)`, bit for bit), and the last row when the
    /// run stopped early between grid points.
    fn every(
        d: &closed_loop::simulate::SimulationResult,
        k: usize,
        samples: usize,
        t_end: f64,
    ) -> Rows {
        let len = d.times.len();
        let mut idx: Vec<usize> = (0..len).step_by(k).collect();
        if len > 0 && idx.last() != Some(&(len - 1)) {
            idx.push(len - 1);
        }
        let time = |i: usize| {
            if i % k == 0 && !(i + 1 == len && d.status != Status::Completed) {
                t_end * (i / k) as f64 / (samples - 1) as f64
            } else {
                d.times[i]
            }
        };
        Rows {
            times: idx.iter().map(|&i| time(i)).collect(),
            plant: idx.iter().map(|&i| d.plant[i].clone()).collect(),
            observer_error: idx
                .iter()
                .filter_map(|&i| d.observer_error.get(i).copied())
                .collect(),
        }
    }
}

/// `DIR/trajectory.svg`: `x_r` (dashed) and `x_c` (solid) for the (up to)
/// two nodes where they differ most, first two components each;
/// `DIR/observer_error.svg`: the observer error norm over time, log scale.
pub(crate) fn plots(
    out: &mut Staging,
    dir: &Path,
    run: &Run,
    n: usize,
    t_end: f64,
) -> Result<(), CliError> {
    let (d, c) = (&run.distributed, &run.centralized);
    let nodes = d.plant.first().map_or(0, Vec::len) / n.max(1);
    // largest deviation per node over the samples both runs share
    let mut dev = vec![0.0f64; nodes];
    for ((tr, xr), (tc, xc)) in d
        .times
        .iter()
        .zip(&d.plant)
        .zip(c.times.iter().zip(&c.plant))
    {
        if tr.to_bits() != tc.to_bits() {
            break;
        }
        for (k, (a, b)) in xr.iter().zip(xc).enumerate() {
            let e = (a - b).abs();
            if e > dev[k / n] || e.is_nan() {
                dev[k / n] = if e.is_nan() { f64::INFINITY } else { e };
            }
        }
    }
    let mut order: Vec<usize> = (0..nodes).collect();
    order.sort_by(|&a, &b| dev[b].total_cmp(&dev[a]).then(a.cmp(&b)));
    let comps: Vec<(usize, String)> = order
        .iter()
        .take(2)
        .flat_map(|&i| (0..n.min(2)).map(move |k| (i * n + k, format!("x{i}_{k}"))))
        .collect();
    let panel = TrajectoryPanel {
        title: format!(
            "plant state of the {} node(s) where the laws differ most (solid: centralized x_c, dashed: distributed x_r)",
            order.len().min(2)
        ),
        t_r: &d.times,
        x_r: &d.plant,
        t_c: &c.times,
        x_c: &c.plant,
    };
    let tp = dir.join("trajectory.svg");
    trajectories(
        &out.stage(tp.clone()),
        &[panel],
        &comps,
        t_end.min(d.t_stop.max(f64::MIN_POSITIVE)),
    )
    .map_err(|e| Staging::failed(&tp, e))?;
    let curve = Curve::solid("distributed observers", &d.times, &d.observer_error);
    let ep = dir.join("observer_error.svg");
    log_lines(
        &out.stage(ep.clone()),
        &[curve],
        "Observer error ||x^ - x|| (all estimates together)",
        "time t [s]",
        "error norm (2-norm)",
    )
    .map_err(|e| Staging::failed(&ep, e))
}
