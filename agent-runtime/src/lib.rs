//! The cover-based distributed observer as agents that run apart
//! (MODEL.md §9).
//!
//! A design file (MODEL.md §8) is run as `N` agents and a plant that share
//! nothing but messages:
//!
//! * every agent `l` keeps its estimates `z_l` (all `x^_li^(p)`,
//!   `O_p ∈ P_l`) and advances them at the samples `t_k = k h` by the exact
//!   zero-order-hold discretization of its local dynamics,
//!   `z_l(t_{k+1}) = Phi_l z_l(t_k) + Psi_l (G_l w_l[k] + H_l y_l(t_k))`
//!   ([`model`], [`discrete`]), with its neighbours' estimates `w_l[k]`
//!   held from their newest usable message;
//! * the plant `x' = A x + B u` is continuous with `u` held ([`plant`]);
//! * messages cross a [`Transport`]: [`InProcess`] (deterministic, no
//!   thread) or, with the feature `zenoh`, Zenoh between processes on one
//!   machine or many, in lock-step so that both give the same bits;
//! * delay, jitter, loss and crashes come from a seeded [`FaultModel`]
//!   decided per message ([`faults`]).
//!
//! # Example
//! ```
//! use agent_runtime::{run, InProcess, RunSettings};
//! use closed_loop::design_file::Design;
//! # std::env::set_current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).unwrap();
//! let text = std::fs::read_to_string("closed-loop/tests/fixtures/scipy/paper12_theta5.json")?;
//! let design = Design::parse(&text)?;
//! let settings = RunSettings { period: 1e-3, samples: 11, ..RunSettings::default() };
//! let out = run(&design, &settings, &mut InProcess, &mut |_| {})?;
//! assert_eq!(out.times.len(), 11);
//! assert!(out.observer_error.last().unwrap() < &out.observer_error[0]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod agent;
pub mod discrete;
pub mod faults;
pub mod model;
pub mod plant;
pub mod report;
pub mod runtime;
#[cfg(feature = "zenoh")]
pub mod zenoh_transport;

#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;

pub use agent::{Agent, AgentGroup, Envelope, ObserverKind, Traffic};
pub use faults::{Crash, FaultModel, FaultSpec};
pub use model::{agent_models, AgentModel};
pub use plant::Plant;
pub use runtime::{
    run, Grid, InProcess, RealtimeReport, RunOutput, RunSettings, RunStatus, Transport,
};

/// Why a run could not be done.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RuntimeError {
    /// Bad settings or options (the message names the option).
    #[error("{0}")]
    Input(String),
    /// The design cannot be run as agents.
    #[error("{0}")]
    Design(String),
    /// A peer could not be reached, or a process died.
    #[error("{0}")]
    Transport(String),
}
