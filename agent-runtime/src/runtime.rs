//! The lock-step run of a design as agents and a plant (MODEL.md §9),
//! and the [`Transport`] seam the agents' messages cross.

use std::time::Instant;

use closed_loop::design_file::Design;

use crate::agent::{Agent, AgentGroup, Envelope, Traffic};
use crate::faults::{FaultModel, FaultSpec};
use crate::model::agent_models;
use crate::plant::Plant;
use crate::RuntimeError;

/// Moves one sample's messages between the groups of agents.
///
/// Lock-step contract: `exchange(k, out)` hands the messages this process's
/// agents send at sample `k` to the network and returns, once every peer
/// has handed in its own for `k`, every message addressed to this
/// process's agents (whatever sample it becomes usable at: the fault
/// model's delay is applied by the receiving group, not the transport).
pub trait Transport {
    /// One lock-step exchange.
    ///
    /// # Errors
    /// [`RuntimeError::Transport`] when a peer cannot be reached or died.
    fn exchange(&mut self, k: u64, outgoing: Vec<Envelope>) -> Result<Vec<Envelope>, RuntimeError>;
}

/// The in-process transport: every agent is in this process, so what is
/// sent is what is received (deterministic, no thread, no runtime).
#[derive(Debug, Default, Clone, Copy)]
pub struct InProcess;

impl Transport for InProcess {
    fn exchange(
        &mut self,
        _k: u64,
        outgoing: Vec<Envelope>,
    ) -> Result<Vec<Envelope>, RuntimeError> {
        Ok(outgoing)
    }
}

/// Settings of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSettings {
    /// The sampling period `h` (seconds); must divide `t_end`.
    pub period: f64,
    /// Recorded samples, equally spaced from 0 to `t_end` inclusive, each a
    /// multiple of `h`.
    pub samples: usize,
    /// Network faults and crashes.
    pub faults: FaultSpec,
    /// A run diverges when a state's magnitude exceeds this (default 1e6).
    pub blowup: f64,
    /// Samples paced by the clock at period `h` (real-time mode).
    pub realtime: bool,
    /// Emulation (MODEL.md §9) or the sampled-data redesign (§9a).
    pub observer: crate::agent::ObserverKind,
}

impl Default for RunSettings {
    fn default() -> Self {
        RunSettings {
            period: 1e-3,
            samples: 201,
            faults: FaultSpec::default(),
            blowup: 1e6,
            realtime: false,
            observer: crate::agent::ObserverKind::Emulation,
        }
    }
}

/// The sampling grid of a run: `K = t_end / h` samples, recorded every
/// `stride` of them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// `h`.
    pub h: f64,
    /// `K`.
    pub steps: u64,
    /// Samples between recorded ones.
    pub stride: u64,
}

impl Grid {
    /// The grid of `t_end` at `settings`.
    ///
    /// # Errors
    /// [`RuntimeError::Input`] when `h` is not positive, does not divide
    /// `t_end`, or the recorded times are not multiples of `h`.
    pub fn new(t_end: f64, settings: &RunSettings) -> Result<Self, RuntimeError> {
        let h = settings.period;
        if !(h.is_finite() && h > 0.0) {
            return Err(RuntimeError::Input(format!(
                "--period {h}: must be a positive number of seconds"
            )));
        }
        let ratio = t_end / h;
        let steps = ratio.round();
        if steps < 1.0 || (ratio - steps).abs() > 1e-9 * ratio.max(1.0) {
            return Err(RuntimeError::Input(format!(
                "--period {h}: does not divide t_end = {t_end} (t_end / h = {ratio})"
            )));
        }
        if steps > 1e9 {
            return Err(RuntimeError::Input(format!(
                "--period {h}: {steps:.0} samples to t_end = {t_end}; at most 1e9"
            )));
        }
        let steps = steps as u64;
        let s = settings.samples;
        if s < 2 || (s as u64 - 1) > steps || steps % (s as u64 - 1) != 0 {
            return Err(RuntimeError::Input(format!(
                "--samples {s}: the {s} recorded times from 0 to {t_end} must fall on multiples of \
                 the period {h} (K = {steps} samples: --samples - 1 must divide K, e.g. {})",
                steps.min(200) + 1
            )));
        }
        Ok(Grid {
            h,
            steps,
            stride: steps / (s as u64 - 1),
        })
    }

    /// `t_k = k h`.
    pub fn time(&self, k: u64) -> f64 {
        k as f64 * self.h
    }
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RunStatus {
    /// Reached `t_end`.
    Completed,
    /// A state's magnitude exceeded the blow-up level at `t`.
    Diverged {
        /// The sample time.
        t: f64,
    },
}

/// What a run gives.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutput {
    /// How it ended.
    pub status: RunStatus,
    /// The last sample time reached.
    pub t_stop: f64,
    /// Recorded times.
    pub times: Vec<f64>,
    /// The plant at the recorded times (`nN` values, node-major).
    pub plant: Vec<Vec<f64>>,
    /// `||all estimate errors||_2` at the recorded times.
    pub observer_error: Vec<f64>,
    /// `I_xr` over `[0, t_stop]`.
    pub i_xr: f64,
    /// Message counts, bytes per agent in agent order.
    pub traffic: Traffic,
    /// Samples computed.
    pub samples_done: u64,
    /// Real-time mode: samples that ended after their deadline.
    pub missed_deadlines: u64,
    /// Wall-clock seconds of the sample loop.
    pub elapsed_s: f64,
    /// The largest agent's run-time data, and the mean (bytes).
    pub memory_per_agent: (usize, f64),
    /// Real-time mode over a message layer: what the clock did to the run.
    pub realtime: Option<RealtimeReport>,
}

/// What real-time mode measured (MODEL.md §9: whatever has arrived is used,
/// and the measured latency is the delay).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RealtimeReport {
    /// Messages received (from other processes and the own one).
    pub messages: u64,
    /// Their mean latency in samples (the sample they were used from minus
    /// their stamp).
    pub mean_latency_samples: f64,
    /// The largest latency in samples.
    pub max_latency_samples: u64,
    /// Samples at which an agent process had no plant output in time (it
    /// used the previous one).
    pub late_outputs: u64,
    /// Samples at which the plant had no control from an agent process in
    /// time (it held the previous one).
    pub late_controls: u64,
}

impl RunOutput {
    /// A run that has not started (status completed, nothing recorded).
    pub(crate) fn new() -> Self {
        RunOutput {
            status: RunStatus::Completed,
            t_stop: 0.0,
            times: Vec::new(),
            plant: Vec::new(),
            observer_error: Vec::new(),
            i_xr: 0.0,
            traffic: Traffic::default(),
            samples_done: 0,
            missed_deadlines: 0,
            elapsed_s: 0.0,
            memory_per_agent: (0, 0.0),
            realtime: None,
        }
    }

    /// The largest and the mean of the agents' run-time data.
    pub(crate) fn set_memory(&mut self, bytes: &[usize]) {
        self.memory_per_agent = (
            bytes.iter().copied().max().unwrap_or(0),
            bytes.iter().sum::<usize>() as f64 / bytes.len().max(1) as f64,
        );
    }

    /// Real-time mode: waits until `deadline` seconds after `start`, or
    /// counts a missed deadline if it has passed.
    pub(crate) fn pace(&mut self, deadline: f64, start: Instant) {
        let now = start.elapsed().as_secs_f64();
        if now > deadline {
            self.missed_deadlines += 1;
        } else {
            std::thread::sleep(std::time::Duration::from_secs_f64(deadline - now));
        }
    }
}

/// Everything one run needs: the agents (in one group) and the plant.
///
/// # Errors
/// As [`Grid::new`] and [`FaultModel::new`]; a design whose loop cannot be
/// assembled.
pub fn build(
    design: &Design,
    settings: &RunSettings,
) -> Result<(Grid, AgentGroup, Plant), RuntimeError> {
    let (grid, group) = build_group(design, settings, 0..design.sys.nodes())?;
    Ok((grid, group, Plant::new(design)))
}

/// The agents `hosted` (ascending ids) of a run, as one process's group.
///
/// # Errors
/// As [`build`].
pub fn build_group(
    design: &Design,
    settings: &RunSettings,
    hosted: std::ops::Range<usize>,
) -> Result<(Grid, AgentGroup), RuntimeError> {
    let grid = Grid::new(design.t_end, settings)?;
    let nodes = design.sys.nodes();
    let faults = FaultModel::new(&settings.faults, grid.h, nodes)?;
    let models = agent_models(design)?;
    let agents: Vec<Agent> = models
        .into_iter()
        .filter(|m| hosted.contains(&m.id))
        .map(|m| Agent::new(m, grid.h, design.saturation, settings.observer))
        .collect();
    let neighbours = hosted.map(|l| design.comm.neighbors(l).to_vec()).collect();
    Ok((grid, AgentGroup::new(agents, neighbours, faults)))
}

/// The observer error `sqrt(sum_l sum ||x^ - x||^2)`, agents in id order.
pub fn observer_error(agents: &[Agent], x: &[f64]) -> f64 {
    combine_errors(agents.iter().map(|a| a.squared_error(x)))
}

/// `sqrt` of the agents' squared errors summed in the order given (every
/// transport sums them in agent order, so the bits agree).
pub fn combine_errors(squared: impl Iterator<Item = f64>) -> f64 {
    squared.sum::<f64>().sqrt()
}

/// Runs `design` with every agent in this process, messages through
/// `transport` (MODEL.md §9's lock-step order at each sample `k`: cold
/// restarts; controls `u(t_k)` to the plant; record; messages stamped `k`
/// exchanged and the usable ones held; agents updated; plant advanced).
///
/// # Errors
/// Bad settings ([`RuntimeError::Input`]), a design whose loop cannot be
/// assembled, a transport failure.
pub fn run(
    design: &Design,
    settings: &RunSettings,
    transport: &mut dyn Transport,
    progress: &mut dyn FnMut(f64),
) -> Result<RunOutput, RuntimeError> {
    let mut go_on = |t| {
        progress(t);
        true
    };
    let out = run_until(design, settings, transport, &mut go_on)?;
    Ok(out.unwrap_or_else(RunOutput::new))
}

/// [`run`], asking `progress` every 1,024 samples whether to go on: `None`
/// when it said no (an interrupted run, e.g. Ctrl-C in a front end).
///
/// # Errors
/// As [`run`].
pub fn run_until(
    design: &Design,
    settings: &RunSettings,
    transport: &mut dyn Transport,
    progress: &mut dyn FnMut(f64) -> bool,
) -> Result<Option<RunOutput>, RuntimeError> {
    let (grid, mut group, mut plant) = build(design, settings)?;
    let mem: Vec<usize> = group.agents().iter().map(Agent::memory_bytes).collect();
    let start = Instant::now();
    let mut out = RunOutput::new();
    out.set_memory(&mem);
    for k in 0..=grid.steps {
        group.begin(k);
        let t = grid.time(k);
        let diverged = plant_largest(plant.state()) > settings.blowup
            || group.agents().iter().any(|a| a.largest() > settings.blowup);
        if k % grid.stride == 0 || k == grid.steps || diverged {
            out.times.push(t);
            out.plant.push(plant.state().to_vec());
            out.observer_error
                .push(observer_error(group.agents(), plant.state()));
        }
        out.t_stop = t;
        if diverged {
            out.status = RunStatus::Diverged { t };
            break;
        }
        if k == grid.steps {
            break;
        }
        for (l, u) in group.controls(k) {
            plant.set_input(l, &u);
        }
        let outgoing = group.outgoing(k);
        let incoming = transport.exchange(k, outgoing)?;
        group.deliver(k, incoming);
        group.update(k, &|l| plant.output(l));
        plant.advance(grid.h);
        out.samples_done = k + 1;
        if settings.realtime {
            out.pace(grid.time(k + 1), start);
        }
        if k % 1024 == 0 && !progress(t) {
            return Ok(None);
        }
    }
    out.i_xr = plant.performance_index();
    out.traffic = group.traffic().clone();
    out.elapsed_s = start.elapsed().as_secs_f64();
    Ok(Some(out))
}

/// The largest magnitude of a state (NaN counts as infinite).
pub(crate) fn plant_largest(x: &[f64]) -> f64 {
    x.iter().fold(0.0f64, |a, v| {
        if v.is_nan() {
            f64::INFINITY
        } else {
            a.max(v.abs())
        }
    })
}
