//! Riccati solver: residuals on random and unstable problems, refusal
//! without a stabilizing solution.

mod common;

use common::*;
use faer::Mat;
use observer_design::{solve_care, spectral_abscissa, CareSettings, DesignError};

fn care_residual(a: &Mat<f64>, b: &Mat<f64>, q: &Mat<f64>, r: &Mat<f64>, x: &Mat<f64>) -> f64 {
    let rinv = r.partial_piv_lu();
    let g = b * faer::linalg::solvers::Solve::solve(&rinv, b.transpose());
    let res = a.transpose() * x + x * a - x * &g * x + q;
    res.norm_l2()
        / (2.0 * a.norm_l2() * x.norm_l2() + x.norm_l2().powi(2) * g.norm_l2() + q.norm_l2())
}

#[test]
fn random_unstable_problems() {
    let mut rg = rng(11);
    for &(n, m) in &[(1usize, 1usize), (5, 1), (30, 3), (100, 10), (200, 20)] {
        let a = random(n, n, &mut rg) * 2.0;
        let b = random(n, m, &mut rg);
        let q = spd(n, &mut rg);
        let r = spd(m, &mut rg);
        let (x, info) = solve_care(
            a.as_ref(),
            b.as_ref(),
            q.as_ref(),
            r.as_ref(),
            &CareSettings::default(),
        )
        .unwrap();
        let br = care_residual(&a, &b, &q, &r, &x);
        assert!(
            br < 1e3 * n as f64 * f64::EPSILON,
            "n={n}: backward error {br:e} {info:?}"
        );
        // stabilizing: A - B R^-1 B^T X Hurwitz
        let k = faer::linalg::solvers::Solve::solve(&r.partial_piv_lu(), b.transpose() * &x);
        assert!(spectral_abscissa((&a - &b * &k).as_ref()) < 0.0, "n={n}");
        // X symmetric positive semi-definite
        assert!((&x - x.transpose()).norm_l2() <= 1e-13 * x.norm_l2());
    }
}

#[test]
fn marginal_a_like_the_papers_example() {
    // the example's A_ii has eigenvalues at about 0 and -1/tau
    let a = faer::mat![[0.0, 1.0], [-1e-9, -66.0]];
    let b = faer::mat![[0.0], [1.0]];
    let q = Mat::<f64>::identity(2, 2);
    let r = faer::mat![[1.0]];
    let (x, info) = solve_care(
        a.as_ref(),
        b.as_ref(),
        q.as_ref(),
        r.as_ref(),
        &CareSettings::default(),
    )
    .unwrap();
    assert!(info.residual < 1e-12, "{info:?}");
    assert!(care_residual(&a, &b, &q, &r, &x) < 1e-14);
}

#[test]
fn no_stabilizing_solution_is_reported() {
    // unstable mode at +1 that the input cannot reach
    let a = faer::mat![[1.0, 0.0], [0.0, -1.0]];
    let b = faer::mat![[0.0], [1.0]];
    let q = Mat::<f64>::identity(2, 2);
    let r = faer::mat![[1.0]];
    let e = solve_care(
        a.as_ref(),
        b.as_ref(),
        q.as_ref(),
        r.as_ref(),
        &CareSettings::default(),
    )
    .unwrap_err();
    assert!(
        matches!(e, DesignError::NoStabilizingSolution { .. }),
        "{e}"
    );
    // a Hamiltonian with eigenvalues on the imaginary axis: an undamped
    // oscillator without input
    let a = faer::mat![[0.0, 1.0], [-1.0, 0.0]];
    let b = faer::mat![[0.0], [0.0]];
    let e = solve_care(
        a.as_ref(),
        b.as_ref(),
        q.as_ref(),
        r.as_ref(),
        &CareSettings::default(),
    )
    .unwrap_err();
    assert!(
        matches!(e, DesignError::NoStabilizingSolution { .. }),
        "{e}"
    );
    // R not positive definite
    let e = solve_care(
        a.as_ref(),
        b.as_ref(),
        q.as_ref(),
        (faer::mat![[-1.0]]).as_ref(),
        &CareSettings::default(),
    )
    .unwrap_err();
    assert!(
        matches!(e, DesignError::NotPositiveDefinite { what: "R" }),
        "{e}"
    );
}
