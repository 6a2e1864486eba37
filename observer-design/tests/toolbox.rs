//! The toolbox against python-control and scipy (`fixtures/toolbox.json`,
//! made by `fixtures/make_toolbox.py`), its refusals, and its properties.
//! Eigenvalues are checked with nalgebra, not with the crate's own (faer's).

mod common;

use common::*;
use faer::linalg::solvers::DenseSolveCore;
use faer::Mat;
use observer_design::{
    acker, care, ctrb, dare, dlqr, dlyap, gram, lqr, lyap, obsv, place, place_with, DesignError,
    Gramian,
};
use proptest::prelude::*;
use serde_json::Value;

fn fixtures() -> &'static Value {
    static F: std::sync::OnceLock<Value> = std::sync::OnceLock::new();
    F.get_or_init(|| {
        let p =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/toolbox.json");
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
    })
}

/// The splitmix64-hashed matrix of `make_toolbox.py`: bit-identical.
fn uniform(seed: u64, rows: usize, cols: usize) -> Mat<f64> {
    Mat::from_fn(rows, cols, |i, j| {
        let mut z = seed
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add((i as u64).wrapping_mul(0xBF58_476D_1CE4_E5B9))
            .wrapping_add((j as u64).wrapping_mul(0x94D0_49BB_1331_11EB));
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / 9_007_199_254_740_992.0 * 2.0 - 1.0
    })
}

struct Problem {
    m: Mat<f64>,
    b: Mat<f64>,
    q: Mat<f64>,
    r: Mat<f64>,
}

fn problem(n: usize) -> Problem {
    let c = uniform(3, 2, n);
    Problem {
        m: uniform(1, n, n) * (1.0 / (n as f64).sqrt()),
        b: uniform(2, n, 3),
        q: Mat::<f64>::identity(n, n) + c.transpose() * &c,
        r: faer::mat![[2.0, 0.5, 0.0], [0.5, 3.0, 0.2], [0.0, 0.2, 1.5]],
    }
}

fn shifted(m: &Mat<f64>, s: f64) -> Mat<f64> {
    let mut a = m.clone();
    for i in 0..a.nrows() {
        a[(i, i)] -= s;
    }
    a
}

fn mat(v: &Value) -> Mat<f64> {
    let rows: Vec<Vec<f64>> = serde_json::from_value(v.clone()).unwrap();
    Mat::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

fn rel(a: &Mat<f64>, b: &Mat<f64>) -> f64 {
    (a - b).norm_l2() / b.norm_l2()
}

/// `X` (n <= 50) or `X V` (n = 200) against the stored solution.
fn solution_error(x: &Mat<f64>, stored: &Value, n: usize) -> f64 {
    if let Some(full) = stored.get("x") {
        rel(x, &mat(full))
    } else {
        rel(&(x * uniform(4, n, 4)), &mat(&stored["xv"]))
    }
}

fn nalgebra_eigenvalues(a: &Mat<f64>) -> Vec<(f64, f64)> {
    let m = nalgebra::DMatrix::from_fn(a.nrows(), a.ncols(), |i, j| a[(i, j)]);
    m.complex_eigenvalues()
        .iter()
        .map(|z| (z.re, z.im))
        .collect()
}

/// Largest distance from a requested pole to the nearest unused
/// eigenvalue, relative to the largest requested modulus.
fn pole_miss(asked: &[(f64, f64)], got: &[(f64, f64)]) -> f64 {
    let scale = asked.iter().map(|p| p.0.hypot(p.1)).fold(1e-300, f64::max);
    let mut free = vec![true; got.len()];
    let mut worst: f64 = 0.0;
    for p in asked {
        let (k, d) = got
            .iter()
            .enumerate()
            .filter(|(k, _)| free[*k])
            .map(|(k, z)| (k, (z.0 - p.0).hypot(z.1 - p.1)))
            .min_by(|x, y| x.1.total_cmp(&y.1))
            .unwrap();
        free[k] = false;
        worst = worst.max(d / scale);
    }
    worst
}

#[test]
fn continuous_and_discrete_solvers_match_python_control_at_10_50_200() {
    for case in fixtures()["cases"].as_array().unwrap() {
        let n = case["n"].as_u64().unwrap() as usize;
        let p = problem(n);
        let ac = shifted(&p.m, case["shift"].as_f64().unwrap());
        let ad = &p.m * case["stable_scale"].as_f64().unwrap();
        let au = shifted(&p.m, case["care_shift"].as_f64().unwrap());
        let adu = &p.m * case["dare_scale"].as_f64().unwrap();
        let x = lyap(ac.as_ref(), p.q.as_ref()).unwrap();
        let e = solution_error(&x, &case["lyap"], n);
        assert!(e < 1e-8, "lyap n={n}: {e:e}");
        let x = dlyap(ad.as_ref(), p.q.as_ref()).unwrap();
        let e = solution_error(&x, &case["dlyap"], n);
        assert!(e < 1e-8, "dlyap n={n}: {e:e}");
        let w = gram(ac.as_ref(), p.b.as_ref(), Gramian::Controllability).unwrap();
        let e = solution_error(&w, &case["gram_c"], n);
        assert!(e < 1e-8, "gram n={n}: {e:e}");
        let s = care(au.as_ref(), p.b.as_ref(), p.q.as_ref(), p.r.as_ref()).unwrap();
        let e = solution_error(&s.x, &case["care"], n);
        assert!(e < 1e-8, "care n={n}: {e:e} (residual {:e})", s.residual);
        assert!(rel(&s.k, &mat(&case["care"]["k"])) < 1e-8, "care K n={n}");
        let s = lqr(au.as_ref(), p.b.as_ref(), p.q.as_ref(), p.r.as_ref()).unwrap();
        assert!(rel(&s.k, &mat(&case["lqr_k"])) < 1e-8, "lqr n={n}");
        let s = dare(adu.as_ref(), p.b.as_ref(), p.q.as_ref(), p.r.as_ref()).unwrap();
        let e = solution_error(&s.x, &case["dare"], n);
        assert!(e < 1e-8, "dare n={n}: {e:e} (residual {:e})", s.residual);
        assert!(rel(&s.k, &mat(&case["dare"]["k"])) < 1e-8, "dare K n={n}");
        let s = dlqr(adu.as_ref(), p.b.as_ref(), p.q.as_ref(), p.r.as_ref()).unwrap();
        assert!(rel(&s.k, &mat(&case["dlqr_k"])) < 1e-8, "dlqr n={n}");
        // the reported closed-loop poles are those of A - BK
        let acl = &adu - &p.b * &s.k;
        let indep = nalgebra_eigenvalues(&acl);
        assert!(pole_miss(&s.poles, &indep) < 1e-10, "dlqr poles n={n}");
        assert!(indep.iter().all(|z| z.0.hypot(z.1) < 1.0));
    }
}

#[test]
fn ctrb_and_obsv_match_python_control() {
    let case = &fixtures()["cases"][0];
    let p = problem(10);
    let c = ctrb(p.m.as_ref(), p.b.as_ref()).unwrap();
    assert!(rel(&c, &mat(&case["ctrb"])) < 1e-13);
    let bt = p.b.transpose().to_owned();
    let o = obsv(p.m.as_ref(), bt.as_ref()).unwrap();
    assert!(rel(&o, &mat(&case["obsv"])) < 1e-13);
}

#[test]
fn place_is_exact_at_10_and_exact_or_refused_at_50() {
    for case in fixtures()["cases"].as_array().unwrap() {
        let Some(pc) = case.get("place") else {
            continue;
        };
        let n = case["n"].as_u64().unwrap() as usize;
        let p = problem(n);
        let poles: Vec<(f64, f64)> = serde_json::from_value::<Vec<[f64; 2]>>(pc["poles"].clone())
            .unwrap()
            .into_iter()
            .map(|z| (z[0], z[1]))
            .collect();
        match place_with(p.m.as_ref(), p.b.as_ref(), &poles, 1e-6) {
            Ok(pl) => {
                let indep = nalgebra_eigenvalues(&(&p.m - &p.b * &pl.k));
                let miss = pole_miss(&poles, &indep);
                assert!(miss < 1e-6, "n={n}: miss {miss:e}");
                if n == 10 {
                    assert!(miss < 1e-9, "n=10: miss {miss:e}");
                    // as well conditioned as scipy's Yang-Tits choice, within 10x
                    let sc = pc["scipy_condition"].as_f64().unwrap();
                    assert!(
                        pl.condition < 10.0 * sc,
                        "cond {} vs scipy {sc}",
                        pl.condition
                    );
                }
            }
            Err(DesignError::PolesMissed {
                achieved,
                max_error,
                ..
            }) => {
                assert!(n > 10, "n=10 must be placed");
                assert!(max_error > 1e-6 && achieved.len() == n);
            }
            Err(e) => panic!("n={n}: {e}"),
        }
    }
}

#[test]
fn acker_agrees_with_place_for_one_input() {
    let a = faer::mat![[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [2.0, -1.0, 0.5]];
    let b = faer::mat![[0.0], [0.0], [1.0]];
    let poles = [(-1.0, 1.0), (-1.0, -1.0), (-2.0, 0.0)];
    let k1 = acker(a.as_ref(), b.as_ref(), &poles).unwrap();
    let k2 = place(a.as_ref(), b.as_ref(), &poles).unwrap();
    assert!(rel(&k1, &k2) < 1e-12);
    // (s + 2)(s^2 + 2 s + 2) = s^3 + 4 s^2 + 6 s + 4 on the companion form
    assert!((k1[(0, 0)] - 6.0).abs() < 1e-12);
    assert!((k1[(0, 1)] - 5.0).abs() < 1e-12);
    assert!((k1[(0, 2)] - 4.5).abs() < 1e-12);
}

#[test]
fn bad_input_is_a_typed_error() {
    let a = faer::mat![[1.0, 2.0], [3.0, 4.0]];
    let rect = faer::mat![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]];
    let i2 = Mat::<f64>::identity(2, 2);
    let b = faer::mat![[0.0], [1.0]];
    let one = faer::mat![[1.0]];
    assert!(matches!(
        lyap(rect.as_ref(), i2.as_ref()),
        Err(DesignError::Shape { what: "A", .. })
    ));
    assert!(matches!(
        dlyap(a.as_ref(), rect.as_ref()),
        Err(DesignError::Shape { what: "Q", .. })
    ));
    let mut nan = a.clone();
    nan[(0, 1)] = f64::NAN;
    assert!(matches!(
        care(nan.as_ref(), b.as_ref(), i2.as_ref(), one.as_ref()),
        Err(DesignError::NonFinite { what: "A" })
    ));
    let mut inf = i2.clone();
    inf[(1, 1)] = f64::INFINITY;
    assert!(matches!(
        dare(a.as_ref(), b.as_ref(), inf.as_ref(), one.as_ref()),
        Err(DesignError::NonFinite { what: "Q" })
    ));
    let neg = faer::mat![[-1.0]];
    assert!(matches!(
        care(a.as_ref(), b.as_ref(), i2.as_ref(), neg.as_ref()),
        Err(DesignError::NotPositiveDefinite { what: "R" })
    ));
    assert!(matches!(
        dlqr(a.as_ref(), b.as_ref(), i2.as_ref(), neg.as_ref()),
        Err(DesignError::NotPositiveDefinite { what: "R" })
    ));
    let asym = faer::mat![[1.0, 0.5], [0.0, 1.0]];
    assert!(matches!(
        lqr(a.as_ref(), b.as_ref(), asym.as_ref(), one.as_ref()),
        Err(DesignError::NotSymmetric { what: "Q", .. })
    ));
    assert!(matches!(
        care(a.as_ref(), rect.as_ref(), i2.as_ref(), one.as_ref()),
        Err(DesignError::Shape { what: "R", .. })
    ));
    // unstabilizable: the unstable second mode gets no input
    let diag = faer::mat![[-1.0, 0.0], [0.0, 2.0]];
    let b1 = faer::mat![[1.0], [0.0]];
    for r in [
        care(diag.as_ref(), b1.as_ref(), i2.as_ref(), one.as_ref()),
        dare(diag.as_ref(), b1.as_ref(), i2.as_ref(), one.as_ref()),
    ] {
        match r {
            Err(DesignError::Uncontrollable {
                property: "stabilizable",
                mode,
                ..
            }) => {
                assert!(mode.starts_with("2.0"), "{mode}")
            }
            other => panic!("{other:?}"),
        }
    }
    // an unstable A has no controllability Gramian
    assert!(matches!(
        gram(a.as_ref(), b.as_ref(), Gramian::Controllability),
        Err(DesignError::Unstable { .. })
    ));
    // dlyap with eigenvalues 2 and 1/2 (product 1) has no unique solution
    let recip = faer::mat![[2.0, 1.0], [0.0, 0.5]];
    assert!(matches!(
        dlyap(recip.as_ref(), i2.as_ref()),
        Err(DesignError::SingularOperator {
            relation: "have product (nearly) 1",
            ..
        })
    ));
    // a pole asked more often than there are inputs
    let a3 = faer::mat![[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 1.0]];
    let b2 = faer::mat![[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]];
    assert!(matches!(
        place(a3.as_ref(), b2.as_ref(), &[(-1.0, 0.0); 3]),
        Err(DesignError::InvalidParameter(_))
    ));
    // dependent inputs
    let bd = faer::mat![[1.0, 2.0], [0.0, 0.0], [1.0, 2.0]];
    assert!(matches!(
        place(
            a3.as_ref(),
            bd.as_ref(),
            &[(-1.0, 0.0), (-2.0, 0.0), (-3.0, 0.0)]
        ),
        Err(DesignError::InvalidParameter(_))
    ));
}

#[test]
fn single_input_placement_at_50_states_is_refused_not_returned_wrong() {
    // the pair where the single-input method once returned a gain whose
    // closed loop had a pole at +4.6: now the miss is an error
    let mut r = rng(50);
    let a = random(50, 50, &mut r);
    let b = random(50, 1, &mut r);
    let poles: Vec<(f64, f64)> = (0..50).map(|k| (-1.0 - 0.1 * k as f64, 0.0)).collect();
    match place(a.as_ref(), b.as_ref(), &poles) {
        Ok(k) => {
            let miss = pole_miss(&poles, &nalgebra_eigenvalues(&(&a - &b * &k)));
            assert!(miss < 1e-6, "returned with a miss of {miss:e}");
        }
        Err(DesignError::PolesMissed {
            achieved,
            max_error,
            ..
        }) => {
            assert!(max_error > 1e-6);
            assert_eq!(achieved.len(), 50);
        }
        Err(e) => panic!("{e}"),
    }
}

fn stable_poles(n: usize, seed: u64) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut k = seed % 3;
    while out.len() < n {
        let re = -0.5 - 0.4 * out.len() as f64;
        if k % 3 == 0 && out.len() + 2 <= n {
            out.push((re, 0.3 + 0.2 * k as f64));
            out.push((re, -0.3 - 0.2 * k as f64));
        } else {
            out.push((re, 0.0));
        }
        k += 1;
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// A stable A and a positive definite Q give a symmetric positive
    /// definite X (continuous and discrete).
    #[test]
    fn lyapunov_solutions_of_stable_systems_are_positive_definite(seed in any::<u64>(), n in 1usize..12) {
        let mut r = rng(seed);
        let a = stable(n, 0.1, &mut r);
        let q = spd(n, &mut r);
        for (x, what) in [
            (lyap(a.as_ref(), q.as_ref()).unwrap(), "lyap"),
            (dlyap((&a * (0.9 / spectral_radius(&a))).as_ref(), q.as_ref()).unwrap(), "dlyap"),
        ] {
            let asym = (&x - x.transpose()).norm_l2() / x.norm_l2();
            prop_assert!(asym < 1e-12, "{} asymmetric {:e}", what, asym);
            let ev = nalgebra::SymmetricEigen::new(nalgebra::DMatrix::from_fn(n, n, |i, j| x[(i, j)])).eigenvalues;
            prop_assert!(ev.iter().all(|&l| l > 0.0), "{}: {:?}", what, ev);
        }
    }

    /// dare's closed loop is Schur stable, and its X is the one of the
    /// equation (residual computed here).
    #[test]
    fn dare_closed_loop_is_schur_stable(seed in any::<u64>(), n in 1usize..10, m in 1usize..4) {
        let mut r = rng(seed);
        let a = random(n, n, &mut r) * 1.5;
        let b = random(n, m, &mut r);
        let q = spd(n, &mut r);
        let rr = spd(m, &mut r) + Mat::<f64>::identity(m, m);
        match dare(a.as_ref(), b.as_ref(), q.as_ref(), rr.as_ref()) {
            Ok(s) => {
                let ev = nalgebra_eigenvalues(&(&a - &b * &s.k));
                prop_assert!(ev.iter().all(|z| z.0.hypot(z.1) < 1.0), "{:?}", ev);
                let x = &s.x;
                let xb = x * &b;
                let inner = &rr + b.transpose() * &xb;
                let inv = inner.partial_piv_lu().inverse();
                let res = a.transpose() * x * &a - x - a.transpose() * &xb * &inv * xb.transpose() * &a + &q;
                prop_assert!(res.norm_l2() <= 1e-7 * (x.norm_l2() * (1.0 + a.norm_l2().powi(2)) + q.norm_l2()));
            }
            // random pairs are stabilizable with probability 1; a refusal
            // must name a nearly unreachable unstable mode
            Err(DesignError::Uncontrollable { margin, .. }) => prop_assert!(margin < 1e-6),
            Err(e) => prop_assert!(false, "{}", e),
        }
    }

    /// place never returns a gain whose poles are not the requested ones.
    #[test]
    fn place_never_returns_wrong_poles(seed in any::<u64>(), n in 1usize..9, m in 1usize..4) {
        let mut r = rng(seed);
        let a = random(n, n, &mut r) * 2.0;
        let b = random(n, m.min(n), &mut r);
        let poles = stable_poles(n, seed);
        match place(a.as_ref(), b.as_ref(), &poles) {
            Ok(k) => {
                let miss = pole_miss(&poles, &nalgebra_eigenvalues(&(&a - &b * &k)));
                prop_assert!(miss < 1e-6, "miss {:e}", miss);
            }
            Err(DesignError::PolesMissed { max_error, .. }) => prop_assert!(max_error > 1e-6),
            Err(DesignError::Uncontrollable { margin, .. }) => prop_assert!(margin < 1e-6),
            Err(e) => prop_assert!(false, "{}", e),
        }
    }
}

fn spectral_radius(a: &Mat<f64>) -> f64 {
    nalgebra_eigenvalues(a)
        .iter()
        .map(|z| z.0.hypot(z.1))
        .fold(0.0, f64::max)
}
