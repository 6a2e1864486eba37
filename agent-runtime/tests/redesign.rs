//! The sampled-data redesign (MODEL.md §9a) against emulation (§9).

use agent_runtime::{run, InProcess, ObserverKind, RunOutput, RunSettings, RunStatus};
use closed_loop::design_file::Design;

fn fixture(name: &str) -> Design {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../closed-loop/tests/fixtures/scipy/"
    );
    Design::parse(&std::fs::read_to_string(format!("{path}{name}")).unwrap()).unwrap()
}

fn go(d: &Design, period: f64, observer: ObserverKind) -> RunOutput {
    let s = RunSettings {
        period,
        samples: 11,
        observer,
        ..RunSettings::default()
    };
    run(d, &s, &mut InProcess, &mut |_| {}).unwrap()
}

fn worst(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, &e| a.max(e))
}

/// With every agent holding the whole plant (the traditional observer),
/// exact initial estimates and no saturation, the redesign's prediction is
/// the plant's own sampled flow and its corrections see zero innovations:
/// the estimates stay exact at every `h`, where emulation's drift by `O(h)`.
#[test]
fn with_the_whole_model_and_exact_estimates_the_redesign_stays_exact() {
    let mut d = fixture("full12_theta7.json");
    d.xhat0 = d.x0.clone();
    d.saturation = 1e9;
    let scale = d.x0.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for h in [1e-3, 1e-2, 5e-2] {
        let dis = go(&d, h, ObserverKind::Discrete);
        let emu = go(&d, h, ObserverKind::Emulation);
        eprintln!(
            "h {h}: discrete {:e}, emulation {:e}",
            worst(&dis.observer_error),
            worst(&emu.observer_error)
        );
        assert!(worst(&dis.observer_error) < 1e-9 * scale, "h = {h}");
        assert!(worst(&emu.observer_error) > 1e-4 * scale, "h = {h}");
    }
}

/// On the cover-based 12-node example the redesign's estimates converge
/// where emulation's lag, at every period tried.
#[test]
fn the_redesign_is_closer_to_the_continuous_loop_than_emulation() {
    let d = fixture("paper12_theta5.json");
    let reference =
        closed_loop::scenario::run_design(&d, &closed_loop::integrate::Bdf::default(), 11).unwrap();
    let dist = |o: &RunOutput| {
        o.plant
            .iter()
            .zip(&reference.distributed.plant)
            .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
            .fold(0.0, f64::max)
    };
    for h in [1e-3, 1e-2, 2e-2] {
        let dis = go(&d, h, ObserverKind::Discrete);
        let emu = go(&d, h, ObserverKind::Emulation);
        eprintln!(
            "h {h}: discrete {:?} dist {:e} gap {:e} err {:e}; emulation {:?} dist {:e} gap {:e} err {:e}",
            dis.status,
            dist(&dis),
            dis.i_xr - reference.centralized.i_x,
            dis.observer_error.last().unwrap(),
            emu.status,
            dist(&emu),
            emu.i_xr - reference.centralized.i_x,
            emu.observer_error.last().unwrap()
        );
        assert_eq!(dis.status, RunStatus::Completed);
        assert!(dist(&dis) < dist(&emu), "h = {h}");
        // the estimates converge: no sampling bias left in them
        assert!(*dis.observer_error.last().unwrap() < 1e-12, "h = {h}");
        assert!(*emu.observer_error.last().unwrap() > 1e-6, "h = {h}");
        assert!(dis.i_xr < emu.i_xr, "h = {h}");
    }
}
