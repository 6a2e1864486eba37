//! `cbdo design` against an independent recomputation of its gains from
//! MODEL.md §4 and §7 (`closed-loop/tests/fixtures/scipy/design_check.py`,
//! scipy and python-control): `L_i`, `Pt_i^{-1}`, `g` and `K`, for the
//! three reference designs, made now by the program as a user makes them.

use std::path::{Path, PathBuf};

mod common;

use common::cbdo;
use serde_json::Value;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../closed-loop/tests/fixtures/scipy")
}

fn matrix(v: &Value) -> Vec<Vec<f64>> {
    serde_json::from_value(v.clone()).unwrap()
}

/// `max |a - b| / max |b|` over one matrix.
fn rel(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    let diff = a
        .iter()
        .flatten()
        .zip(b.iter().flatten())
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    if scale > 0.0 {
        diff / scale
    } else {
        diff
    }
}

fn check(name: &str, networks: &str, args: &[&str]) {
    let dir = common::tmp("design-check", name);
    let out = dir.join("design.json");
    let st = cbdo()
        .args(["design", "--physical"])
        .arg(fixtures().join(format!("{networks}.csv")))
        .arg("--comm")
        .arg(fixtures().join(format!("{networks}.comm.csv")))
        .args(args)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let d: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let r: Value = serde_json::from_str(
        &std::fs::read_to_string(fixtures().join(format!("{name}.design.json"))).unwrap(),
    )
    .unwrap();
    let nodes = d["nodes"].as_u64().unwrap() as usize;
    for i in 0..nodes {
        let e = rel(&matrix(&d["L"][i]), &matrix(&r["L"][i]));
        assert!(e < 1e-13, "{name}: L_{i} differs by {e:e}");
        let e = rel(&matrix(&d["Pt_inv"][i]), &matrix(&r["Pt_inv"][i]));
        assert!(e < 1e-11, "{name}: Pt_inv_{i} differs by {e:e}");
    }
    let (g, gr) = (
        d["coupling"].as_f64().unwrap(),
        r["coupling"].as_f64().unwrap(),
    );
    assert!(
        (g - gr).abs() <= 1e-13 * gr,
        "{name}: g = {g}, recomputed {gr}"
    );
    let key = |k: &Value| (k["i"].as_u64().unwrap(), k["j"].as_u64().unwrap());
    let ks = d["K"].as_array().unwrap();
    let kr = r["K"].as_array().unwrap();
    assert_eq!(ks.len(), kr.len(), "{name}: K blocks");
    for (a, b) in ks.iter().zip(kr) {
        assert_eq!(key(a), key(b), "{name}");
        let e = rel(&matrix(&a["value"]), &matrix(&b["value"]));
        assert!(e < 1e-12, "{name}: K{:?} differs by {e:e}", key(a));
    }
}

#[test]
fn paper_cover_design_matches_model_4_and_7() {
    check("paper12_theta5", "net12", &["--theta", "5"]);
}

#[test]
fn traditional_observer_design_matches_model_4_and_7() {
    check(
        "full12_theta7",
        "net12",
        &["--theta", "7", "--cover", "full"],
    );
}

#[test]
fn paper_example_design_matches_model_4_and_7() {
    check("paper47_theta15", "demo47", &["--theta", "15"]);
}
