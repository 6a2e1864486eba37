//! Theorem 1's condition (MODEL.md §4) against an independent computation:
//! `tests/fixtures/scipy/theorem1.py` (numpy and scipy, `L_i` rebuilt from
//! MODEL.md's formula, `theta_min` by a 200-per-decade scan and brentq)
//! on the design files there.

use closed_loop::design_file::Design;
use observer_design::{theorem1_bound, HighGainSettings};
use std::path::Path;

/// A fixture design, its raw JSON and the scipy computation's values.
fn fixture(name: &str) -> (Design, serde_json::Value, serde_json::Value) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/scipy");
    let text = std::fs::read_to_string(dir.join(format!("{name}.json"))).unwrap();
    let reference = std::fs::read_to_string(dir.join(format!("{name}.theorem1.json"))).unwrap();
    (
        Design::parse(&text).unwrap(),
        serde_json::from_str(&text).unwrap(),
        serde_json::from_str(&reference).unwrap(),
    )
}

fn check(name: &str) {
    let (design, raw, r) = fixture(name);
    let s = HighGainSettings {
        theta: raw["theta"].as_f64().unwrap(),
        gamma: raw["gamma"].as_f64(),
        ..Default::default()
    };
    let b = theorem1_bound(
        &design.sys,
        &design.k,
        &design.comm,
        design.cover.sets(),
        &s,
    )
    .unwrap();
    let close = |what: &str, ours: f64, key: &str, tol: f64| {
        let theirs = r[key].as_f64().unwrap_or_else(|| panic!("{name}: {key}"));
        let rel = (ours - theirs).abs() / theirs.abs().max(1e-300);
        assert!(
            rel <= tol,
            "{name}: {what} = {ours:e}, scipy {theirs:e} (rel {rel:.2e})"
        );
    };
    let c = &b.constants;
    close("lam_O", c.lam_o, "lam_o", 1e-10);
    close("lam_A", c.lam_a, "lam_a", 1e-12);
    close("lam_bar", c.lam_bar, "lam_bar", 0.0);
    close("||A||", c.norm_a, "norm_a", 1e-12);
    close("||B||", c.norm_b, "norm_b", 1e-12);
    close("rho", c.rho, "rho", 1e-12);
    close("lam_P1", b.lam_p1, "lam_p1", 1e-9);
    close("D(theta)", b.d, "d", 1e-9);
    // the bisection stops at a relative width of 1e-9
    close("theta_min", b.theta_min.unwrap(), "theta_min", 1e-8);
    assert_eq!(b.gamma_min.is_none(), r["gamma_min"].is_null(), "{name}");
    if let Some(g) = b.gamma_min {
        close("gamma_min", g, "gamma_min", 1e-9);
    }
}

#[test]
fn paper_cover_12_nodes() {
    check("paper12_theta5");
}

#[test]
fn traditional_cover_12_nodes() {
    check("full12_theta7");
}

#[test]
fn paper_cover_47_nodes() {
    check("paper47_theta15");
}

/// Above `theta_min`, `gamma_min` is the threshold of the condition as
/// MODEL.md prints it (with `lam_P = gamma lam_P1`): a gamma 0.1 % above
/// it satisfies the inequality, 0.1 % below does not.
#[test]
fn gamma_min_is_the_threshold_of_the_printed_condition() {
    let (design, _, r) = fixture("paper12_theta5");
    let theta = 3.0 * r["theta_min"].as_f64().unwrap();
    let s = HighGainSettings {
        theta,
        gamma: Some(1.0),
        ..Default::default()
    };
    let b = theorem1_bound(
        &design.sys,
        &design.k,
        &design.comm,
        design.cover.sets(),
        &s,
    )
    .unwrap();
    let c = &b.constants;
    let g_min = b.gamma_min.expect("D > 0 above theta_min");
    assert!(b.d > 0.0 && g_min > 0.0);
    let holds = |gamma: f64| {
        let lam_p = gamma * b.lam_p1;
        gamma
            > (c.lam_a + 2.0 * lam_p * c.lam_bar * (c.norm_a + c.rho * c.norm_b))
                / (2.0 * theta * c.lam_o)
    };
    assert!(holds(g_min * 1.001) && !holds(g_min * 0.999));
    assert!((b.gamma_margin.unwrap() - 1.0 / g_min).abs() <= 1e-12 / g_min);
}
