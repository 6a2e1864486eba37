//! The closed loop against an independent implementation: scipy's Radau
//! (rtol 1e-12) on the equations of MODEL.md §4–6 assembled in Python from
//! the same design files (`tests/fixtures/scipy/`, made by
//! `make_reference.py` there, which also says how the designs were made).
//!
//! A mistake in the assembly (a fused estimate, a coupling weight, a
//! saturated input, the layout of the initial state) changes the
//! trajectories by far more than the integrators' errors, so these tests
//! check the equations as much as the integration. The bounds are about
//! ten times the errors measured when they were written (at rtol 1e-10:
//! 1e-10 to 3e-10 on the states and `I_xr`; at the defaults, 1.5e-8 and
//! 2.2e-8). A 0.1 % change of the saturation level moves the 47-node
//! states by 1.5e-6, a 0.1 % change of the coupling gain by 2e-9.

use closed_loop::design_file::Design;
use closed_loop::integrate::{Bdf, Integrator};
use closed_loop::scenario::run_design;
use closed_loop::simulate::Status;
use std::path::Path;

struct Reference {
    i_xr: f64,
    i_xc: f64,
    observer_error_final: f64,
    states: usize,
    samples: Vec<Vec<f64>>,
    observer_error: Vec<f64>,
}

fn fixture(name: &str) -> (Design, Reference) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/scipy");
    let text = std::fs::read_to_string(dir.join(format!("{name}.json"))).unwrap();
    let design = Design::parse(&text).unwrap();
    let r: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join(format!("{name}.scipy.json"))).unwrap(),
    )
    .unwrap();
    let num = |k: &str| r[k].as_f64().unwrap_or_else(|| panic!("{name}: {k}"));
    let samples = r["samples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|row| {
            row.as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect()
        })
        .collect();
    let observer_error = r["observer_error"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let reference = Reference {
        observer_error,
        i_xr: num("I_xr"),
        i_xc: num("I_xc"),
        observer_error_final: num("observer_error_final"),
        states: r["states"].as_u64().unwrap() as usize,
        samples,
    };
    (design, reference)
}

/// Simulates the design and returns (largest plant-state error over the
/// samples relative to the largest reference state, relative error of
/// `I_xr`, of `I_xc`, largest observer-error difference over the samples
/// relative to the largest reference observer error).
fn errors(name: &str, bdf: &dyn Integrator) -> [f64; 4] {
    let (design, reference) = fixture(name);
    let run = run_design(&design, bdf, reference.samples.len()).unwrap();
    let d = &run.distributed;
    assert_eq!(d.status, Status::Completed, "{name}");
    assert_eq!(run.dim, reference.states, "{name}: closed-loop dimension");
    assert_eq!(d.plant.len(), reference.samples.len(), "{name}");
    let scale = reference
        .samples
        .iter()
        .flatten()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let mut e_x = 0.0f64;
    for (a, b) in d.plant.iter().zip(&reference.samples) {
        assert_eq!(a.len(), b.len(), "{name}: plant dimension");
        for (p, q) in a.iter().zip(b) {
            e_x = e_x.max((p - q).abs() / scale);
        }
    }
    // the observer error over time, and at the end
    assert_eq!(d.observer_error.len(), reference.observer_error.len());
    let e_scale = reference
        .observer_error
        .iter()
        .fold(0.0f64, |m, v| m.max(*v));
    let e_obs = d
        .observer_error
        .iter()
        .zip(&reference.observer_error)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs() / e_scale));
    let final_error = *d.observer_error.last().unwrap();
    let final_ref = reference.observer_error_final;
    assert!(
        (final_error <= 1e-12 && final_ref <= 1e-12)
            || (final_error - final_ref).abs() <= 1e-6 * final_ref,
        "{name}: final observer error {final_error:e} (scipy {final_ref:e})"
    );
    let e_ixr = (d.i_x - reference.i_xr).abs() / reference.i_xr;
    let e_ixc = (run.centralized.i_x - reference.i_xc).abs() / reference.i_xc;
    eprintln!(
        "{name}: e_x {e_x:.2e}, I_xr {e_ixr:.2e}, I_xc {e_ixc:.2e}, observer error {e_obs:.2e}"
    );
    [e_x, e_ixr, e_ixc, e_obs]
}

fn tight() -> Bdf {
    Bdf {
        rtol: 1e-10,
        atol: 1e-12,
        ..Default::default()
    }
}

/// Simulates the design and checks its errors against the bounds on the
/// states, on `I_xr` and on `I_xc`.
fn check(name: &str, bdf: &dyn Integrator, bounds: [f64; 4]) {
    let errs = errors(name, bdf);
    let whats = ["states", "I_xr", "I_xc", "observer error"];
    for ((e, b), what) in errs.into_iter().zip(bounds).zip(whats) {
        assert!(e <= b, "{name}: {what} error {e:e} above {b:e}");
    }
}

/// The bounds at rtol 1e-10.
const TIGHT: [f64; 4] = [2e-9, 2e-9, 5e-9, 2e-9];

/// The paper's example (47 nodes, theta = 15, saturation active early):
/// at a tight tolerance the two implementations agree to the
/// integrators' accuracy.
#[test]
fn paper_example_matches_scipy() {
    check("paper47_theta15", &tight(), TIGHT);
}

/// The default tolerances (rtol 1e-8, atol 1e-10) on the same example:
/// the accuracy the speed comparisons are made at.
#[test]
fn paper_example_at_default_tolerances() {
    check("paper47_theta15", &Bdf::default(), [2e-7; 4]);
}

/// A small generated network at a moderate theta.
#[test]
fn small_network_matches_scipy() {
    check("paper12_theta5", &tight(), TIGHT);
}

/// The traditional observer (one cover set of all nodes) through the same
/// code.
#[test]
fn traditional_observer_matches_scipy() {
    check("full12_theta7", &tight(), TIGHT);
}

/// Strong, partly one-way physical couplings (`|A_ij|` up to 0.7, made by
/// `make_coupled.py`): the observer's physical-neighbour terms and their
/// fusion weights move these trajectories by far more than the bounds
/// (a weight of 1 instead of `1/N_{j,l}`, or the term's sign flipped, is
/// caught here; with the example's couplings of 1e-9 it was not).
#[test]
fn strongly_coupled_directed_network_matches_scipy() {
    check("coupled12_theta5", &tight(), TIGHT);
}

/// Two outputs per node and the centralized LQR truncated to the physical
/// neighbours (made by `make_multi.py` from the strongly coupled design):
/// `L_i C_i` with full 2 x 2 blocks, gains `K_ij` on every physical
/// neighbour, agents fusing up to three estimates of a node.
#[test]
fn multi_output_nodes_with_truncated_lqr_gains_match_scipy() {
    check("multi12_theta5", &tight(), TIGHT);
}

/// The exponential spans of the linear pieces (`closed_loop::expo`) on
/// the paper's example at the default tolerances, and at a tight one on
/// the strongly coupled design, whose couplings between blocks the exact
/// solves must iterate on.
#[test]
fn exponential_spans_match_scipy() {
    check(
        "paper47_theta15",
        &closed_loop::expo::PiecewiseExp::default(),
        [2e-7; 4],
    );
    let tight_exp = closed_loop::expo::PiecewiseExp {
        bdf: tight(),
        ..Default::default()
    };
    check("coupled12_theta5", &tight_exp, TIGHT);
    check("multi12_theta5", &tight_exp, TIGHT);
}
