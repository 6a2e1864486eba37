//! What a run reports: the centralized reference over its interval and
//! `summary.json` (MODEL.md §9), shared by every front end.

use closed_loop::assembly::centralized_matrix;
use closed_loop::design_file::Design;
use closed_loop::integrate::{Bdf, IntegrationError};
use closed_loop::simulate::{simulate_linear, SimulationResult, SimulationSettings};
use serde_json::{json, Value};

use crate::agent::ObserverKind;
use crate::runtime::{RunOutput, RunSettings, RunStatus};

/// The centralized law `u = K x` over the run's interval, sampled at its
/// recorded times (the BDF at its default tolerances, as `cbdo simulate`).
///
/// # Errors
/// The integrator's.
pub fn centralized_reference(
    design: &Design,
    out: &RunOutput,
) -> Result<SimulationResult, IntegrationError> {
    let s = SimulationSettings {
        t_end: out.t_stop.max(f64::MIN_POSITIVE),
        samples: out.times.len().max(2),
        blowup: 1e6,
    };
    simulate_linear(
        centralized_matrix(&design.sys, &design.k),
        design.sys.n(),
        &design.x0,
        &s,
        &Bdf::default(),
    )
}

/// The name of an observer kind in summaries and options.
pub fn observer_name(kind: ObserverKind) -> &'static str {
    match kind {
        ObserverKind::Emulation => "emulation",
        ObserverKind::Discrete => "discrete",
    }
}

/// `summary.json` of a run: status, `t_stop`, `I_xr`, `I_xc`, the gap, the
/// final observer error, the traffic, the speed, the memory per agent and
/// the faults.
pub fn summary_json(
    settings: &RunSettings,
    transport: &str,
    processes: usize,
    design: &Design,
    out: &RunOutput,
    i_xc: f64,
) -> Value {
    let t = &out.traffic;
    let f = &settings.faults;
    let secs = out.t_stop.max(f64::MIN_POSITIVE);
    let per_agent: Vec<f64> = t.bytes.iter().map(|&(_, b)| b as f64 / secs).collect();
    let max = per_agent.iter().copied().fold(0.0, f64::max);
    let mean = per_agent.iter().sum::<f64>() / per_agent.len().max(1) as f64;
    let crashes: Vec<Value> = f
        .crashes
        .iter()
        .map(|c| json!({"agent": c.agent, "t1": c.t1, "t2": c.t2, "warm": c.warm}))
        .collect();
    json!({
        "status": match out.status { RunStatus::Completed => "completed", RunStatus::Diverged { .. } => "diverged" },
        "t_stop": out.t_stop,
        "I_xr": out.i_xr,
        "I_xc": i_xc,
        "gap": out.i_xr - i_xc,
        "observer_error_final": out.observer_error.last().copied().unwrap_or(f64::NAN),
        "period": settings.period,
        "observer": observer_name(settings.observer),
        "samples_done": out.samples_done,
        "agents": design.sys.nodes(),
        "transport": transport,
        "processes": processes,
        "messages_sent": t.sent,
        "messages_lost": t.lost,
        "messages_dropped_at_down_agents": t.dropped_down,
        "bytes_sent": t.bytes.iter().map(|b| b.1).sum::<u64>(),
        "bytes_per_agent_per_second": {"max": max, "mean": mean},
        "samples_per_second": out.samples_done as f64 / out.elapsed_s.max(1e-12),
        "elapsed_s": out.elapsed_s,
        "missed_deadlines": out.missed_deadlines,
        "memory_per_agent_bytes": {"max": out.memory_per_agent.0, "mean": out.memory_per_agent.1},
        "realtime": out.realtime.as_ref().map(|r| json!({
            "messages": r.messages,
            "mean_latency_samples": r.mean_latency_samples,
            "max_latency_samples": r.max_latency_samples,
            "late_outputs": r.late_outputs,
            "late_controls": r.late_controls,
        })),
        "faults": {"delay": f.delay, "jitter": f.jitter, "loss": f.loss, "seed": f.seed, "crashes": crashes},
    })
}
