//! Lyapunov and Sylvester solvers: residuals on random, unstable, badly
//! scaled and nearly defective matrices; the two methods must agree.

mod common;

use common::*;
use faer::Mat;
use observer_design::{solve_lyapunov, solve_sylvester, DesignError, LyapunovMethod};

const EPS: f64 = f64::EPSILON;

#[test]
fn stable_random_both_methods_agree() {
    let mut r = rng(1);
    for &n in &[1usize, 2, 5, 30, 100, 250] {
        let a = stable(n, 0.5, &mut r);
        let q = spd(n, &mut r);
        let (xb, ib) =
            solve_lyapunov(a.as_ref(), q.as_ref(), LyapunovMethod::BartelsStewart).unwrap();
        let (xs, is) = solve_lyapunov(a.as_ref(), q.as_ref(), LyapunovMethod::Sign).unwrap();
        assert_eq!(is.method, LyapunovMethod::Sign);
        let tol = 100.0 * n as f64 * EPS;
        assert!(lyap_backward(&a, &q, &xb) < tol, "n={n} BS {:?}", ib);
        assert!(lyap_backward(&a, &q, &xs) < tol, "n={n} sign {:?}", is);
        let diff = (&xb - &xs).norm_l2() / xb.norm_l2();
        assert!(diff < 1e-8, "n={n}: methods differ by {diff:e}");
        // symmetric, positive definite (A Hurwitz, Q > 0)
        assert!((&xb - xb.transpose()).norm_l2() <= 1e-14 * xb.norm_l2());
        let ev = xb.self_adjoint_eigenvalues(faer::Side::Lower).unwrap();
        assert!(
            ev.iter().all(|&l| l > 0.0),
            "n={n}: X not positive definite"
        );
    }
}

#[test]
fn unstable_but_regular() {
    let mut r = rng(2);
    for &n in &[3usize, 20, 80] {
        // eigenvalues on both sides of the axis, none summing to zero (shift keeps them apart)
        let mut a = random(n, n, &mut r);
        for i in 0..n {
            a[(i, i)] += if i % 2 == 0 { 3.0 } else { -3.0 };
        }
        let q = spd(n, &mut r);
        let (x, info) = solve_lyapunov(a.as_ref(), q.as_ref(), LyapunovMethod::Auto).unwrap();
        assert_eq!(
            info.method,
            LyapunovMethod::BartelsStewart,
            "n={n}: sign must refuse an unstable A"
        );
        assert!(
            lyap_backward(&a, &q, &x) < 100.0 * n as f64 * EPS,
            "n={n} {info:?}"
        );
    }
}

#[test]
fn badly_scaled() {
    let mut r = rng(3);
    let n = 12;
    let a0 = stable(n, 1.0, &mut r);
    // D A D^-1 with D = diag(10^(k/2)), entries spanning 11 decades
    let d: Vec<f64> = (0..n).map(|k| 10f64.powf(k as f64 / 2.0)).collect();
    let a = Mat::from_fn(n, n, |i, j| d[i] * a0[(i, j)] / d[j]);
    let q = Mat::<f64>::identity(n, n);
    for m in [LyapunovMethod::BartelsStewart, LyapunovMethod::Sign] {
        let (x, info) = solve_lyapunov(a.as_ref(), q.as_ref(), m).unwrap();
        assert!(
            lyap_backward(&a, &q, &x) < 1e4 * n as f64 * EPS,
            "{m:?} {info:?}"
        );
    }
}

#[test]
fn nearly_defective() {
    // a Jordan block at -1 with a tiny perturbation: eigenvalues nearly equal
    let n = 8;
    let mut a = Mat::<f64>::zeros(n, n);
    for i in 0..n {
        a[(i, i)] = -1.0 + 1e-9 * i as f64;
        if i + 1 < n {
            a[(i, i + 1)] = 1.0;
        }
    }
    let q = Mat::<f64>::identity(n, n);
    for m in [LyapunovMethod::BartelsStewart, LyapunovMethod::Sign] {
        let (x, info) = solve_lyapunov(a.as_ref(), q.as_ref(), m).unwrap();
        assert!(lyap_backward(&a, &q, &x) < 1e3 * EPS, "{m:?} {info:?}");
    }
}

#[test]
fn complex_pairs_in_the_schur_form() {
    // rotation-dominated matrix: every Schur block is 2x2
    let n = 10;
    let mut a = Mat::<f64>::zeros(n, n);
    for k in 0..n / 2 {
        let (i, w) = (2 * k, 1.0 + k as f64);
        a[(i, i)] = -0.1;
        a[(i + 1, i + 1)] = -0.1;
        a[(i, i + 1)] = w;
        a[(i + 1, i)] = -w;
    }
    let mut r = rng(5);
    let a = &a + random(n, n, &mut r) * 0.05;
    let q = spd(n, &mut r);
    let (x, _) = solve_lyapunov(a.as_ref(), q.as_ref(), LyapunovMethod::BartelsStewart).unwrap();
    assert!(lyap_backward(&a, &q, &x) < 1e3 * EPS);
}

#[test]
fn sylvester_random_rectangular() {
    let mut r = rng(4);
    for &(m, k) in &[(1usize, 1usize), (5, 3), (40, 25), (120, 60)] {
        let a = stable(m, 0.5, &mut r);
        let mut b = random(k, k, &mut r);
        for i in 0..k {
            b[(i, i)] += 4.0; // eigenvalues near +4: never cancel those of A
        }
        let c = random(m, k, &mut r);
        let (x, info) = solve_sylvester(a.as_ref(), b.as_ref(), c.as_ref()).unwrap();
        let res = (&a * &x + &x * &b - &c).norm_l2()
            / (a.norm_l2() * x.norm_l2() + x.norm_l2() * b.norm_l2() + c.norm_l2());
        assert!(
            res < 100.0 * (m + k) as f64 * EPS,
            "{m}x{k}: {res:e} {info:?}"
        );
    }
    // A X + X B = C with eigenvalues 1 and -1 is singular
    let a = faer::mat![[1.0]];
    let b = faer::mat![[-1.0]];
    let c = faer::mat![[1.0]];
    assert!(matches!(
        solve_sylvester(a.as_ref(), b.as_ref(), c.as_ref()).unwrap_err(),
        DesignError::SingularOperator { .. }
    ));
}
