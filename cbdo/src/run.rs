//! `cbdo run`: a design file as sampled-data agents exchanging messages.

use std::path::PathBuf;
use std::process::ExitCode;

use agent_runtime::{Crash, FaultSpec, InProcess, ObserverKind, RunOutput, RunSettings, RunStatus};
use clap::Args;
use closed_loop::design_file::Design;
use closed_loop::integrate::IntegrationStats;
use closed_loop::output::{write_observer_error_csv, write_trajectory_csv};
use closed_loop::scenario::Run;
use closed_loop::simulate::{SimulationResult, Status};

use super::output::Staging;
use super::CliError;

/// Run a design file (MODEL.md §8) as agents that share nothing but
/// messages (MODEL.md §9).
///
/// Every agent advances its own estimates at the samples t_k = k H by the
/// exact zero-order-hold discretization of its local observer, holding its
/// neighbours' newest usable messages; the plant is continuous with the
/// inputs held between samples. Messages can be delayed, jittered and lost,
/// and agents can crash and restart, all seeded: the same options and seed
/// give the same bits.
///
/// Writes what `cbdo simulate` writes (trajectory.csv at --samples times,
/// which must be multiples of H; observer_error.csv; trajectory.svg and
/// observer_error.svg against the centralized law) and summary.json with
/// status, t_stop, I_xr, I_xc, observer_error_final, messages_sent,
/// messages_lost, bytes_sent, bytes_per_agent_per_second (max, mean),
/// samples_per_second and memory_per_agent_bytes.
///
/// Exit codes: 0 success, 2 bad input or options, 3 the loop diverged.
///
/// Examples:
///
///   cbdo run design.json --period 1e-3 --out run1
///
///   cbdo run design.json --period 1e-3 --delay 5e-3 --loss 0.1 --crash 4@2..3:warm --seed 7
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The design file.
    design: PathBuf,
    #[command(flatten)]
    s: SampledArgs,
    /// Where the agents' messages travel: local (this process, deterministic)
    /// or zenoh (--processes agent processes and this one as the plant, on
    /// loopback; the same bits as local).
    #[arg(long, default_value = "local", value_parser = ["local", "zenoh"])]
    transport: String,
    /// Agent processes of the zenoh transport (the agents split evenly).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u16).range(1..=64))]
    processes: u16,
    /// Seconds to wait for a process (to appear, or for a sample's frame).
    #[arg(long, default_value_t = 10.0)]
    timeout: f64,
    /// Output folder.
    #[arg(long, value_name = "DIR", default_value = "out")]
    out: PathBuf,
}

/// The sampling and fault options every process of a run shares.
#[derive(Debug, Args, Clone)]
pub struct SampledArgs {
    /// Sampling period H in seconds; must divide the design's t_end.
    #[arg(long, value_name = "H")]
    period: f64,
    /// Message delay in seconds, rounded to the nearest whole sample
    /// (0: exchange, then update, at every sample).
    #[arg(
        long,
        default_value_t = 0.0,
        value_name = "D",
        allow_negative_numbers = true
    )]
    delay: f64,
    /// Extra delay of each message, uniform on [0, J] seconds in whole samples.
    #[arg(
        long,
        default_value_t = 0.0,
        value_name = "J",
        allow_negative_numbers = true
    )]
    jitter: f64,
    /// Probability that a message is lost, in [0, 1), independently per message.
    #[arg(
        long,
        default_value_t = 0.0,
        value_name = "P",
        allow_negative_numbers = true
    )]
    loss: f64,
    /// Agent J is down on [T1, T2) seconds: it neither updates nor sends,
    /// and the plant holds its last input; then it restarts with its
    /// estimates reset to xhat0 (cold, the default) or kept (:warm).
    /// Repeat for several crashes.
    #[arg(long, value_name = "J@T1..T2[:warm]")]
    crash: Vec<Crash>,
    /// Seed of the loss and jitter draws.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Recorded samples, from 0 to t_end inclusive (each a multiple of H),
    /// in [2, 10^7].
    #[arg(long, default_value_t = 201, value_parser = super::ranges::samples)]
    samples: usize,
    /// Pace the samples by the clock at period H and count missed deadlines.
    /// Over Zenoh the processes then stop waiting for each other: whatever
    /// has arrived by its deadline is used, a message's measured latency
    /// becomes its delay, and summary.json reports the latencies (the run
    /// then depends on timing, by design).
    #[arg(long)]
    realtime: bool,
    /// How the continuous observer is sampled: emulation (MODEL.md §9, the
    /// exact zero-order hold of the continuous observer, an O(H) bias) or
    /// discrete (§9a: a correction step, then the model's exact prediction
    /// with the control estimates held; no sampling bias in the estimates).
    #[arg(long, default_value = "emulation", value_parser = ["emulation", "discrete"])]
    observer: String,
}

impl SampledArgs {
    pub(crate) fn settings(&self) -> RunSettings {
        RunSettings {
            period: self.period,
            samples: self.samples,
            faults: FaultSpec {
                delay: self.delay,
                jitter: self.jitter,
                loss: self.loss,
                crashes: self.crash.clone(),
                seed: self.seed,
            },
            blowup: 1e6,
            realtime: self.realtime,
            observer: if self.observer == "discrete" {
                ObserverKind::Discrete
            } else {
                ObserverKind::Emulation
            },
        }
    }

    /// The options as arguments of another `cbdo` process.
    pub(crate) fn to_args(&self) -> Vec<String> {
        let mut v = vec![
            format!("--period={:e}", self.period),
            format!("--delay={:e}", self.delay),
            format!("--jitter={:e}", self.jitter),
            format!("--loss={:e}", self.loss),
            format!("--seed={}", self.seed),
            format!("--samples={}", self.samples),
        ];
        for c in &self.crash {
            v.push(format!(
                "--crash={}@{:e}..{:e}:{}",
                c.agent,
                c.t1,
                c.t2,
                if c.warm { "warm" } else { "cold" }
            ));
        }
        if self.realtime {
            v.push("--realtime".into());
        }
        v.push(format!("--observer={}", self.observer));
        v
    }
}

/// Reads and checks a design file.
pub(crate) fn read_design(path: &std::path::Path) -> Result<Design, CliError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::input(format!("{}: {e}", path.display())))?;
    Design::parse(&text).map_err(|e| CliError::input(format!("{}: {e}", path.display())))
}

pub fn run(a: RunArgs) -> Result<ExitCode, CliError> {
    let design = read_design(&a.design)?;
    let states = closed_loop::assembly::state_count(&design.sys, &design.cover);
    super::check_memory(
        super::estimated_bytes(states, 0, design.sys.n() * design.sys.nodes(), a.s.samples),
        None,
        &format!(
            "running {states} observer and plant states with {} samples",
            a.s.samples
        ),
    )?;
    let settings = a.s.settings();
    // every check of the options before anything runs or is written
    agent_runtime::runtime::build_group(&design, &settings, 0..0).map_err(CliError::input)?;
    if !(a.timeout.is_finite() && a.timeout > 0.0 && a.timeout < 1e6) {
        return Err(CliError::input(format!(
            "--timeout {}: must be a positive number of seconds below 1e6",
            a.timeout
        )));
    }
    // the output folder before the run, so that a bad one fails first
    let files = Staging::in_dir(&a.out)?;
    let pb = super::time_bar(
        design.t_end,
        format!("running {} agents", design.sys.nodes()),
    );
    let mut report = |t| super::report_time(&pb, t);
    let out = if a.transport == "zenoh" {
        super::processes::run_zenoh(
            &a.design,
            &design,
            &a.s,
            a.processes as usize,
            a.timeout,
            &mut report,
        )
    } else {
        agent_runtime::run(&design, &settings, &mut InProcess, &mut report).map_err(CliError::input)
    };
    pb.finish_and_clear();
    let out = out?;
    let reference = centralized(&design, &out)?;
    let procs = if a.transport == "zenoh" {
        a.processes as usize + 1
    } else {
        1
    };
    write_outputs(
        files,
        &a.out,
        &a.transport,
        procs,
        &a.s,
        &design,
        &out,
        reference,
    )
}

/// The centralized law `u = K x` over the run's interval
/// ([`agent_runtime::report::centralized_reference`]).
pub(crate) fn centralized(design: &Design, out: &RunOutput) -> Result<SimulationResult, CliError> {
    agent_runtime::report::centralized_reference(design, out)
        .map_err(|e| CliError::numerical(format!("the centralized reference: {e}")))
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn write_outputs(
    mut files: Staging,
    dir: &std::path::Path,
    transport: &str,
    processes: usize,
    a: &SampledArgs,
    design: &Design,
    out: &RunOutput,
    centralized: SimulationResult,
) -> Result<ExitCode, CliError> {
    let n = design.sys.n();
    let csv = dir.join("trajectory.csv");
    write_trajectory_csv(&files.stage(csv.clone()), n, &out.times, &out.plant)
        .map_err(|e| Staging::failed(&csv, e))?;
    let ep = dir.join("observer_error.csv");
    write_observer_error_csv(&files.stage(ep.clone()), &out.times, &out.observer_error)
        .map_err(|e| Staging::failed(&ep, e))?;
    let summary = agent_runtime::report::summary_json(
        &a.settings(),
        transport,
        processes,
        design,
        out,
        centralized.i_x,
    );
    let sp = dir.join("summary.json");
    files.write(
        sp.clone(),
        serde_json::to_string_pretty(&summary).map_err(CliError::numerical)?,
    )?;
    let run = Run {
        theta: f64::NAN,
        gamma: f64::NAN,
        distributed: as_simulation(out),
        centralized,
        dim: 0,
    };
    super::simulate::plots(&mut files, dir, &run, n, design.t_end)?;
    super::simulate::design_report(&mut files, dir, design, &summary, "cbdo run")?;
    files.commit()?;
    let t = &out.traffic;
    say!(
        "{} agents, {} samples of {} s in {:.1} ms ({:.0} samples/s); {} messages sent, {} lost",
        design.sys.nodes(),
        out.samples_done,
        a.period,
        out.elapsed_s * 1e3,
        out.samples_done as f64 / out.elapsed_s.max(1e-12),
        t.sent,
        t.lost
    );
    say!(
        "I_xr = {:.9}, I_xc = {:.9}, I_xr - I_xc = {:.4e}; observer error at t_stop = {:.3e}",
        out.i_xr,
        run.centralized.i_x,
        out.i_xr - run.centralized.i_x,
        out.observer_error.last().copied().unwrap_or(f64::NAN)
    );
    if let Some(r) = &out.realtime {
        say!(
            "real time over the message layer: mean latency {:.3} samples (max {}), {} late plant outputs, {} late controls",
            r.mean_latency_samples, r.max_latency_samples, r.late_outputs, r.late_controls
        );
    }
    if a.realtime {
        say!(
            "real time: {} of {} samples missed their deadline",
            out.missed_deadlines,
            out.samples_done
        );
    }
    say!(
        "wrote {} and trajectory.csv, observer_error.csv, trajectory.svg, observer_error.svg, report.html",
        sp.display()
    );
    if let RunStatus::Diverged { t } = out.status {
        eprintln!(
            "error: the loop diverged at t = {t:.6} s (a state beyond the blow-up level 1e6)"
        );
        return Ok(ExitCode::from(3));
    }
    Ok(ExitCode::SUCCESS)
}

/// The run in the shape of a simulation result, for the plots.
fn as_simulation(out: &RunOutput) -> SimulationResult {
    SimulationResult {
        adaptive_gains: Vec::new(),
        status: match out.status {
            RunStatus::Completed => Status::Completed,
            RunStatus::Diverged { t } => Status::Diverged {
                t,
                index: 0,
                value: f64::INFINITY,
            },
        },
        t_stop: out.t_stop,
        times: out.times.clone(),
        plant: out.plant.clone(),
        observer_error: out.observer_error.clone(),
        saturation_active: Vec::new(),
        saturation_span: None,
        i_x: out.i_xr,
        stats: IntegrationStats::default(),
    }
}
