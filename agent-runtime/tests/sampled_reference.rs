//! The agent runtime against an independent implementation of MODEL.md §9
//! (`tests/fixtures/sampled_reference.py`: numpy and scipy, written from
//! MODEL.md), on the 12-node fixture with a 2-sample delay, a cold and a
//! warm crash. The reference is exact up to rounding (matrix exponentials
//! for the agents and the plant, Van Loan's integral for `I_x`), so the
//! bounds are near rounding: a wrong order within a sample, a crash or
//! restart rule, or a delay off by one moves the results by far more.

use agent_runtime::{run, Crash, FaultSpec, InProcess, RunSettings};
use closed_loop::design_file::Design;
use serde_json::Value;

#[test]
fn the_runtime_matches_the_independent_sampled_reference() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let r: Value = serde_json::from_str(
        &std::fs::read_to_string(format!(
            "{root}/agent-runtime/tests/fixtures/sampled12.reference.json"
        ))
        .unwrap(),
    )
    .unwrap();
    let design = Design::parse(
        &std::fs::read_to_string(format!("{root}/{}", r["design"].as_str().unwrap())).unwrap(),
    )
    .unwrap();
    let s = &r["settings"];
    let crashes = s["crashes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| Crash {
            agent: c["agent"].as_u64().unwrap() as usize,
            t1: c["t1"].as_f64().unwrap(),
            t2: c["t2"].as_f64().unwrap(),
            warm: c["warm"].as_bool().unwrap(),
        })
        .collect();
    let settings = RunSettings {
        period: s["period"].as_f64().unwrap(),
        samples: s["samples"].as_u64().unwrap() as usize,
        faults: FaultSpec {
            delay: s["delay"].as_f64().unwrap(),
            crashes,
            ..FaultSpec::default()
        },
        ..RunSettings::default()
    };
    let out = run(&design, &settings, &mut InProcess, &mut |_| {}).unwrap();
    let f = |v: &Value| v.as_f64().unwrap();
    let plant: Vec<Vec<f64>> = r["plant"]
        .as_array()
        .unwrap()
        .iter()
        .map(|row| row.as_array().unwrap().iter().map(f).collect())
        .collect();
    assert_eq!(out.plant.len(), plant.len());
    let scale = plant.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
    for (k, (a, b)) in out.plant.iter().zip(&plant).enumerate() {
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < 1e-11 * scale, "sample {k}: {x} vs {y}");
        }
    }
    for (a, b) in out
        .observer_error
        .iter()
        .zip(r["observer_error"].as_array().unwrap())
    {
        assert!((a - f(b)).abs() < 1e-10 * f(b), "{a} vs {b}");
    }
    let ix = f(&r["I_xr"]);
    assert!(
        (out.i_xr - ix).abs() < 1e-10 * ix,
        "I_xr {} vs {ix}",
        out.i_xr
    );
}
