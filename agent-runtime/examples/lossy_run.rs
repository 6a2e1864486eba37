//! The paper's example as agents that exchange messages, with 10 % of the
//! messages lost and one agent down for a second (MODEL.md §9), against the
//! centralized law.
//!
//! `cargo run --release -p agent-runtime --example lossy_run [NODES]`

use agent_runtime::report::centralized_reference;
use agent_runtime::{Crash, FaultSpec, InProcess, RunSettings};
use closed_loop::scenario::{example, CoverKind};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let nodes = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(12);
    let sc = example(nodes, 0.85, CoverKind::Paper, 1)?;
    let (design, _) = sc.design_file(7.0, None)?;
    let settings = RunSettings {
        period: 1e-3,
        faults: FaultSpec {
            loss: 0.1,
            crashes: vec![Crash {
                agent: 0,
                t1: 1.0,
                t2: 2.0,
                warm: true,
            }],
            seed: 3,
            ..Default::default()
        },
        ..Default::default()
    };
    let out = agent_runtime::run(&design, &settings, &mut InProcess, &mut |_| {})?;
    let reference = centralized_reference(&design, &out)?;
    println!(
        "{nodes} agents: {} messages, {} lost; I_xr = {:.6}, I_xc = {:.6}; observer error at {} s: {:.2e}",
        out.traffic.sent,
        out.traffic.lost,
        out.i_xr,
        reference.i_x,
        out.t_stop,
        out.observer_error.last().copied().unwrap_or(f64::NAN)
    );
    Ok(())
}
