//! Agreement with scipy and python-control on fixed problems
//! (`fixtures/reference.json`, made by `fixtures/make_fixtures.py`).

use faer::Mat;
use observer_design::{
    lqr, pbh_controllability, pbh_observability, place_with, solve_care, solve_lyapunov,
    CareSettings, LyapunovMethod, PBH_TOLERANCE,
};
use serde_json::Value;

fn fixtures() -> Value {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/reference.json");
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn mat(v: &Value) -> Mat<f64> {
    let rows: Vec<Vec<f64>> = serde_json::from_value(v.clone()).unwrap();
    Mat::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

fn rel(a: &Mat<f64>, b: &Mat<f64>) -> f64 {
    (a - b).norm_l2() / b.norm_l2()
}

#[test]
fn lyapunov_matches_scipy() {
    for case in fixtures()["lyapunov"].as_array().unwrap() {
        let (a, q, x) = (mat(&case["a"]), mat(&case["q"]), mat(&case["x"]));
        for m in [LyapunovMethod::BartelsStewart, LyapunovMethod::Sign] {
            let (got, _) = solve_lyapunov(a.as_ref(), q.as_ref(), m).unwrap();
            assert!(
                rel(&got, &x) < 1e-11,
                "n={} {m:?}: {:e}",
                a.nrows(),
                rel(&got, &x)
            );
        }
    }
}

#[test]
fn care_and_lqr_match_scipy_and_python_control() {
    for case in fixtures()["care"].as_array().unwrap() {
        let (a, b, q, r) = (
            mat(&case["a"]),
            mat(&case["b"]),
            mat(&case["q"]),
            mat(&case["r"]),
        );
        let (x, info) = solve_care(
            a.as_ref(),
            b.as_ref(),
            q.as_ref(),
            r.as_ref(),
            &CareSettings::default(),
        )
        .unwrap();
        assert!(
            rel(&x, &mat(&case["x"])) < 1e-9,
            "n={}: {:e} {info:?}",
            a.nrows(),
            rel(&x, &mat(&case["x"]))
        );
        assert!(info.residual < 1e-12, "{info:?}");
        let s = lqr(a.as_ref(), b.as_ref(), q.as_ref(), r.as_ref()).unwrap();
        assert!(rel(&s.k, &mat(&case["k"])) < 1e-9);
        assert!(rel(&s.x, &mat(&case["x"])) < 1e-9);
    }
}

#[test]
fn place_matches_python_control() {
    for case in fixtures()["place"].as_array().unwrap() {
        let (a, b) = (mat(&case["a"]), mat(&case["b"]));
        let poles: Vec<(f64, f64)> = case["poles"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| (p.as_f64().unwrap(), 0.0))
            .collect();
        let p = place_with(a.as_ref(), b.as_ref(), &poles, 1e-8).unwrap();
        assert!(
            rel(&p.k, &mat(&case["k"])) < 1e-8,
            "n={}: {:e}",
            a.nrows(),
            rel(&p.k, &mat(&case["k"]))
        );
    }
}

#[test]
fn pbh_agrees_with_python_control_ranks() {
    for case in fixtures()["rank"].as_array().unwrap() {
        let (a, b, c) = (mat(&case["a"]), mat(&case["b"]), mat(&case["c"]));
        let n = a.nrows();
        let rc = case["ctrb_rank"].as_u64().unwrap() as usize;
        let ro = case["obsv_rank"].as_u64().unwrap() as usize;
        assert_eq!(
            pbh_controllability(a.as_ref(), b.as_ref(), PBH_TOLERANCE)
                .failing()
                .len(),
            n - rc
        );
        assert_eq!(
            pbh_observability(a.as_ref(), c.as_ref(), PBH_TOLERANCE)
                .failing()
                .len(),
            n - ro
        );
    }
}
