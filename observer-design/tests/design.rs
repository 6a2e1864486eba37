//! Per-node high-gain design, the example's system and controller gains.

mod common;

use common::*;
use cover_graph::{random_grid, rewire_communication, CommNetwork, PhysicalNetwork};
use faer::Mat;
use observer_design::*;
use proptest::prelude::*;

fn example(nodes: usize, seed: u64) -> (PhysicalNetwork, BlockSystem, MicrogridParameters) {
    let e = random_grid(nodes, 3.0, seed);
    let p = PhysicalNetwork::from_edges(nodes, &e, false).unwrap();
    let par = MicrogridParameters::random(nodes, seed);
    let sys = microgrid_system(&p, &par).unwrap();
    (p, sys, par)
}

#[test]
fn chain_gain_is_the_characteristic_polynomial() {
    assert_eq!(chain_gain(&[-1.0, -2.0]), vec![3.0, 2.0]);
    assert_eq!(chain_gain(&[-1.0, -2.0, -3.0]), vec![6.0, 11.0, 6.0]);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// A random observable single-output node of order 2..5, in arbitrary
    /// coordinates: A - L C is Hurwitz, its abscissa grows with theta, and
    /// P is symmetric positive definite and solves its Lyapunov equation,
    /// and Pt^-1 is P^-1 mapped back to the node's coordinates.
    #[test]
    fn high_gain_design_properties(seed in any::<u64>(), n in 2usize..5, theta in 1.0f64..30.0) {
        let mut r = rng(seed);
        let a = random(n, n, &mut r);
        let c = random(1, n, &mut r);
        prop_assume!(check_observable(a.as_ref(), c.as_ref()).is_ok());
        let s = HighGainSettings { theta, ..Default::default() };
        let d = match design_node(3, &a, &c, &s) {
            Ok(d) => d,
            Err(DesignError::NotHurwitz { node, .. }) => { prop_assert_eq!(node, 3); return Ok(()); }
            Err(e) => return Err(TestCaseError::fail(e.to_string())),
        };
        prop_assert!(d.error_abscissa < 0.0);
        // independent check in the original coordinates at moderate gain:
        // A - L C is Hurwitz and its abscissa is theta * abscissa(Lam). In
        // random coordinates A - L C is far from normal (its norm can be 1e5
        // times its eigenvalues), so the two computations may differ by the
        // eigenvalue perturbation bound eps ||A - L C|| kappa, kappa at most
        // cond(T) (T the observability matrix) times the modest eigenvector
        // condition of Lam, for which 1e3 stands.
        if theta <= 5.0 {
            let e = &a - &d.l * &c;
            let direct = spectral_abscissa(e.as_ref());
            let mut t = Mat::<f64>::zeros(n, n);
            let mut row = c.clone();
            for k in 0..n {
                for j in 0..n {
                    t[(k, j)] = row[(0, j)];
                }
                row = &row * &a;
            }
            let sv = t.singular_values().unwrap();
            let cond_t = sv[0] / sv[n - 1];
            let tol = 1e-5 * d.error_abscissa.abs() + 1e3 * f64::EPSILON * e.norm_l2() * cond_t;
            prop_assert!(direct < 0.0);
            prop_assert!((direct - d.error_abscissa).abs() <= tol, "{} vs {} (tolerance {})", direct, d.error_abscissa, tol);
        }
        let sym = (&d.p - d.p.transpose()).norm_l2() / d.p.norm_l2();
        prop_assert!(sym < 1e-12);
        let ev = d.p.self_adjoint_eigenvalues(faer::Side::Lower).unwrap();
        prop_assert!(ev.iter().all(|&l| l > 0.0));
        // P solves P Lam + Lam^T P = -2 gamma I (MODEL.md §4), Lam rebuilt
        // here from L alone: in the coordinates z = T x (T the observability
        // matrix), Lam = theta^-1 Gamma (A_z - L_z C_z) Gamma^-1 with
        // Gamma = diag(theta^{n-1}, ..., 1). The map through T costs
        // eps cond(T), Gamma's scaling up to theta^{n-1} more; skip the few
        // cases where that drowns the check (a P of another equation
        // leaves a residual of the order of the scale).
        let t = obsv(a.as_ref(), c.as_ref()).unwrap();
        let sv = t.singular_values().unwrap();
        let cond_t = sv[0] / sv[n - 1];
        if cond_t < 1e4 {
            let ti = faer::linalg::solvers::DenseSolveCore::inverse(&t.partial_piv_lu());
            let ez = &t * (&a - &d.l * &c) * &ti;
            let gam: Vec<f64> = (0..n).map(|k| theta.powi((n - 1 - k) as i32)).collect();
            let lam = Mat::from_fn(n, n, |i, j| gam[i] * ez[(i, j)] / gam[j] / theta);
            let res = &d.p * &lam + lam.transpose() * &d.p + Mat::<f64>::identity(n, n) * (2.0 * s.gamma());
            let scale = 2.0 * d.p.norm_l2() * lam.norm_l2() + 2.0 * s.gamma();
            let amplification = cond_t * theta.powi(n as i32 - 1);
            prop_assert!(res.norm_l2() <= 1e-10 * amplification * scale, "residual {:e} of {:e} (cond T {:e})", res.norm_l2(), scale, cond_t);
            // the consensus weight mapped back (MODEL.md §4):
            // Pt^-1 = T^-1 Pt_z^-1 T with Pt_z^-1 = Gamma^-1 P^-1 Gamma
            let pinv = faer::linalg::solvers::DenseSolveCore::inverse(&d.p.partial_piv_lu());
            let ptz = Mat::from_fn(n, n, |i, j| pinv[(i, j)] * gam[j] / gam[i]);
            let want = &ti * &ptz * &t;
            let size = ti.norm_l2() * ptz.norm_l2() * t.norm_l2();
            let err = (&d.pt_inv - &want).norm_l2();
            prop_assert!(err <= 1e-12 * size, "Pt^-1 off by {:e} of {:e}", err, size);
        }
        // high gain: Lam tends to the nominal chain A_c - Hbar C_c (abscissa -1)
        // as theta grows (the perturbation is O(1 / theta)), so A - L C decays
        // about theta times faster
        let big = (100.0 * theta).max(1000.0);
        let db = design_node(3, &a, &c, &HighGainSettings { theta: big, ..Default::default() }).unwrap();
        prop_assert!((db.lam_abscissa + 1.0).abs() < 0.05, "{}", db.lam_abscissa);
        prop_assert!(db.error_abscissa < -0.9 * big);
    }
}

#[test]
fn example_node_matches_model_formulas() {
    // n = 2: L = [3 theta, 2 theta^2], Lam -> [[-3, 1], [-2, 0]] as theta grows
    let (_, sys, _) = example(10, 1);
    for theta in [2.0, 7.0, 15.0] {
        let s = HighGainSettings {
            theta,
            ..Default::default()
        };
        let d = design_node(0, sys.a_ii(0), sys.c(0), &s).unwrap();
        assert!((d.l[(0, 0)] - 3.0 * theta).abs() < 1e-12);
        assert!((d.l[(1, 0)] - 2.0 * theta * theta).abs() < 1e-9);
        // P solves P Lam + Lam^T P = -2 gamma I with Lam = theta^-1 Gamma (A - L C) Gamma^-1
        let g = [theta, 1.0];
        let e = sys.a_ii(0) - &d.l * sys.c(0);
        let lam = Mat::from_fn(2, 2, |i, j| g[i] * e[(i, j)] / g[j] / theta);
        let res =
            &d.p * &lam + lam.transpose() * &d.p + Mat::<f64>::identity(2, 2) * (2.0 * s.gamma());
        assert!(res.norm_l2() < 1e-9 * s.gamma(), "{}", res.norm_l2());
        // Pt^-1 = Gamma^-1 P^-1 Gamma
        let pinv = faer::linalg::solvers::DenseSolveCore::inverse(&d.p.partial_piv_lu());
        let want = Mat::from_fn(2, 2, |i, j| pinv[(i, j)] * g[j] / g[i]);
        assert!((&want - &d.pt_inv).norm_l2() < 1e-12 * want.norm_l2());
        assert!((s.coupling(2) - 100.0 * theta.powi(3)).abs() < 1e-6);
    }
}

#[test]
fn design_of_all_nodes_and_bad_theta() {
    let (_, sys, _) = example(200, 2);
    let ds = design_nodes(&sys, &HighGainSettings::default()).unwrap();
    assert_eq!(ds.len(), 200);
    assert!(ds.iter().all(|d| d.lam_abscissa < 0.0));
    let e = design_nodes(
        &sys,
        &HighGainSettings {
            theta: 0.5,
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(matches!(e, DesignError::InvalidParameter(_)));
    // an unobservable node is named
    let a = faer::mat![[-1.0, 0.0], [0.0, -2.0]];
    let c = faer::mat![[1.0, 0.0]];
    assert_eq!(
        design_node(7, &a, &c, &HighGainSettings::default()).unwrap_err(),
        DesignError::Unobservable { node: 7 }
    );
}

#[test]
fn multi_output_nodes_get_the_decay_rate() {
    let mut r = rng(9);
    let a = random(4, 4, &mut r);
    let c = random(2, 4, &mut r);
    for theta in [1.0, 5.0, 20.0] {
        let d = design_node(
            0,
            &a,
            &c,
            &HighGainSettings {
                theta,
                alpha: 1.0,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(
            d.error_abscissa <= -theta * (1.0 - 1e-9),
            "theta {theta}: {}",
            d.error_abscissa
        );
    }
}

#[test]
fn decoupling_gain_makes_the_closed_loop_block_diagonal() {
    let (_, sys, par) = example(30, 3);
    let k = decoupling_gains(&sys, &par, None).unwrap();
    let acl = sys.dense_a() + sys.dense_b() * dense_gain(&sys, &k);
    for i in 0..30 {
        for j in 0..30 {
            let blk = Mat::from_fn(2, 2, |r, c| acl[(2 * i + r, 2 * j + c)]);
            if i != j {
                assert!(blk.norm_max() < 1e-20, "({i},{j}) {}", blk.norm_max());
            } else {
                let mut ev: Vec<f64> = eigenvalues(blk.as_ref()).iter().map(|z| z.0).collect();
                ev.sort_by(f64::total_cmp);
                assert!(
                    (ev[0] + 1.0 / par.tau[i]).abs() < 1e-8 && (ev[1] + 1.0).abs() < 1e-8,
                    "{ev:?}"
                );
            }
        }
        let kii = &k.iter().find(|b| b.i == i && b.j == i).unwrap().value;
        assert!((kii[(0, 0)] + 1.0 / par.tau[i]).abs() < 1e-6 && (kii[(0, 1)] + 1.0).abs() < 1e-9);
    }
}

#[test]
fn truncated_and_localized_lqr() {
    let (p, sys, _) = example(25, 4);
    let (kt, rep) = truncated_lqr(&sys, 1.0, 1.0).unwrap();
    assert!(rep.truncated_abscissa < 0.0 && rep.full_abscissa < 0.0);
    assert!(
        rep.truncated_cost >= rep.full_cost * (1.0 - 1e-9),
        "{rep:?}"
    );
    // every kept block is in N_i ∪ {i}
    for b in &kt {
        assert!(b.i == b.j || p.neighbors(b.i).contains(&(b.j as u32)));
    }
    // localized with enough hops reproduces the truncated exact gain
    let kl = localized_lqr(&sys, 25, 1.0, 1.0).unwrap();
    let (dt, dl) = (dense_gain(&sys, &kt), dense_gain(&sys, &kl));
    assert!(
        (&dt - &dl).norm_l2() < 1e-8 * dt.norm_l2(),
        "{}",
        (&dt - &dl).norm_l2()
    );
    // two hops: close, and stabilizing
    let k2 = localized_lqr(&sys, 2, 1.0, 1.0).unwrap();
    let d2 = dense_gain(&sys, &k2);
    let err = (&dt - &d2).norm_l2() / dt.norm_l2();
    assert!(err < 1e-3, "2-hop error {err:e}");
    let acl = sys.dense_a() + sys.dense_b() * &d2;
    assert!(spectral_abscissa(acl.as_ref()) < 0.0);
}

#[test]
fn lambda_op_is_positive_for_connected_sets() {
    let e = random_grid(60, 3.0, 5);
    let c = rewire_communication(60, &e, 0.85, 6);
    let comm = CommNetwork::from_edges(60, &c).unwrap();
    let phys = PhysicalNetwork::from_edges(60, &e, false).unwrap();
    let pr = cover_solver::CoverProblem::new(&phys, &comm).unwrap();
    use cover_solver::CoverStrategy;
    let cover = cover_solver::PaperGreedy::default()
        .solve(&pr)
        .unwrap()
        .cover;
    let l = lambda_op(&comm, cover.sets());
    assert!(l > 0.0 && l <= 1.0, "{l}");
    // a single node set: L + S = [1]
    assert!((lambda_op(&comm, &[vec![0]]) - 1.0).abs() < 1e-12);
    // a path of two: [[2, -1], [-1, 1]] has smallest eigenvalue (3 - sqrt 5) / 2
    let (u, v) = comm.edges()[0];
    assert!((lambda_op(&comm, &[vec![u, v]]) - (3.0 - 5f64.sqrt()) / 2.0).abs() < 1e-12);
}

/// An odd cycle tells the Laplacian from the signless one (on bipartite
/// sets, trees and even cycles, the two are similar): a triangle with a
/// pendant node. The triangle alone gives [[3,-1,-1],[-1,2,-1],[-1,-1,2]],
/// smallest eigenvalue 2 - sqrt 3 (the signless matrix's is 1); the whole
/// set less, and the edge to the pendant node counts only inside a set
/// that holds both ends.
#[test]
fn lambda_op_of_a_triangle() {
    let list = cover_graph::EdgeList {
        edges: vec![(0, 1), (1, 2), (2, 0), (2, 3)],
    };
    let comm = CommNetwork::from_edges(4, &list).unwrap();
    let tri = lambda_op(&comm, &[vec![0, 1, 2]]);
    assert!((tri - (2.0 - 3f64.sqrt())).abs() < 1e-12, "{tri}");
    // L of the whole set plus S_i, minimized over i: computed here by
    // nalgebra from the Laplacian written out
    let lap = [
        [2.0, -1.0, -1.0, 0.0],
        [-1.0, 2.0, -1.0, 0.0],
        [-1.0, -1.0, 3.0, -1.0],
        [0.0, 0.0, -1.0, 1.0],
    ];
    let want = (0..4)
        .map(|i| {
            let m = nalgebra::Matrix4::from_fn(|r, c| {
                lap[r][c] + if r == i && c == i { 1.0 } else { 0.0 }
            });
            m.symmetric_eigenvalues().min()
        })
        .fold(f64::INFINITY, f64::min);
    let all = lambda_op(&comm, &[vec![0, 1, 2, 3]]);
    assert!((all - want).abs() < 1e-12, "{all} against {want}");
    assert!(all < tri);
    // the minimum over the sets
    let both = lambda_op(&comm, &[vec![0, 1, 2], vec![0, 1, 2, 3]]);
    assert_eq!(both.to_bits(), all.to_bits());
}

/// A multi-output node against MODEL.md §4 rebuilt in the test: `X` the
/// stabilizing solution of the dual Riccati equation of the shifted pair
/// `(A + alpha theta I, C)` (its residual checked here), `L = X C^T`,
/// `Lam = (A - L C) / theta`, `P` solving `P Lam + Lam^T P = -2 gamma I`,
/// `Pt^-1 = P^-1`, and the two abscissas of what was designed.
#[test]
fn multi_output_design_matches_model_formulas() {
    let mut r = rng(17);
    let (n, m) = (4, 2);
    let a = random(n, n, &mut r);
    let c = random(m, n, &mut r);
    for (theta, alpha, gamma) in [(1.0, 1.0, None), (6.0, 0.5, Some(3.0)), (20.0, 2.0, None)] {
        let s = HighGainSettings {
            theta,
            alpha,
            gamma,
            ..Default::default()
        };
        let d = design_node(0, &a, &c, &s).unwrap();
        let shift = alpha * theta;
        let mut ash = a.transpose().to_owned();
        for i in 0..n {
            ash[(i, i)] += shift;
        }
        let ct = c.transpose().to_owned();
        let (x, _) = solve_care(
            ash.as_ref(),
            ct.as_ref(),
            Mat::<f64>::identity(n, n).as_ref(),
            Mat::<f64>::identity(m, m).as_ref(),
            &CareSettings::default(),
        )
        .unwrap();
        // (A + s I) X + X (A + s I)^T - X C^T C X + I = 0
        let aw = ash.transpose().to_owned();
        let res = &aw * &x + &x * aw.transpose() - &x * &ct * &c * &x + Mat::<f64>::identity(n, n);
        assert!(
            res.norm_l2() < 1e-9 * (1.0 + x.norm_l2() * x.norm_l2()),
            "{}",
            res.norm_l2()
        );
        let l = &x * &ct;
        assert!(
            (&l - &d.l).norm_l2() <= 1e-10 * l.norm_l2(),
            "L of theta {theta}"
        );
        let e = &a - &d.l * &c;
        let lam = &e * (1.0 / theta);
        let res =
            &d.p * &lam + lam.transpose() * &d.p + Mat::<f64>::identity(n, n) * (2.0 * s.gamma());
        let scale = 2.0 * d.p.norm_l2() * lam.norm_l2() + 2.0 * s.gamma();
        assert!(
            res.norm_l2() <= 1e-11 * scale,
            "P of theta {theta}: {:e}",
            res.norm_l2()
        );
        let prod = &d.pt_inv * &d.p;
        assert!(
            (&prod - Mat::<f64>::identity(n, n)).norm_l2() < 1e-10,
            "Pt^-1 P of theta {theta}"
        );
        let want = spectral_abscissa(e.as_ref());
        assert!((d.error_abscissa - want).abs() <= 1e-9 * want.abs());
        assert!((d.lam_abscissa - want / theta).abs() <= 1e-9 * want.abs() / theta);
        // the decay rate alpha theta that the shift asks for
        assert!(
            want <= -shift * (1.0 - 1e-9),
            "theta {theta}, alpha {alpha}: {want}"
        );
    }
}

/// Chain poles of the user's choosing: `L = diag(theta, ..., theta^n) Hbar`
/// with `Hbar` the coefficients of their polynomial, and at high gain
/// `Lam` tends to the nominal chain, whose abscissa is the largest pole.
#[test]
fn chosen_chain_poles_set_the_gain() {
    let a = faer::mat![[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.3, -0.2, 0.1]];
    let c = faer::mat![[1.0, 0.0, 0.0]];
    let poles = vec![-2.0, -3.0, -4.0];
    let hbar = chain_gain(&poles);
    assert_eq!(hbar, vec![9.0, 26.0, 24.0]);
    for theta in [1.0, 3.0, 400.0] {
        let s = HighGainSettings {
            theta,
            chain_poles: Some(poles.clone()),
            ..Default::default()
        };
        let d = design_node(0, &a, &c, &s).unwrap();
        for k in 0..3 {
            let want = theta.powi(k as i32 + 1) * hbar[k];
            assert!(
                (d.l[(k, 0)] - want).abs() <= 1e-12 * want,
                "L[{k}] at theta {theta}"
            );
        }
        if theta > 100.0 {
            assert!((d.lam_abscissa + 2.0).abs() < 0.01, "{}", d.lam_abscissa);
        }
    }
}

/// Every refusal of the design's settings, each condition on its own, and
/// a node whose `Lam(theta)` is not Hurwitz (MODEL.md §4).
#[test]
fn the_design_refuses_bad_settings_one_by_one() {
    let a = faer::mat![[0.0, 1.0], [-1.0, -3.0]];
    let c = faer::mat![[1.0, 0.0]];
    let refused = |s: HighGainSettings| {
        matches!(
            design_node(0, &a, &c, &s),
            Err(DesignError::InvalidParameter(_))
        )
    };
    let with = |theta: f64, gamma: Option<f64>, poles: Option<Vec<f64>>| HighGainSettings {
        theta,
        gamma,
        chain_poles: poles,
        ..Default::default()
    };
    for alpha in [f64::NAN, 0.0, -1.0, f64::INFINITY] {
        let s = HighGainSettings {
            alpha,
            ..Default::default()
        };
        assert!(refused(s), "alpha {alpha}");
    }
    assert!(!refused(HighGainSettings {
        alpha: 1e-3,
        ..Default::default()
    }));
    for theta in [f64::NAN, 0.99, f64::INFINITY] {
        assert!(refused(with(theta, None, None)), "theta {theta}");
    }
    for gamma in [f64::NAN, 0.0, -1.0, f64::INFINITY] {
        assert!(refused(with(2.0, Some(gamma), None)), "gamma {gamma}");
    }
    for poles in [
        vec![-1.0],
        vec![-1.0, 0.0],
        vec![f64::NAN, -1.0],
        vec![-1.0, -2.0, -3.0],
    ] {
        assert!(
            refused(with(2.0, None, Some(poles.clone()))),
            "poles {poles:?}"
        );
    }
    // the limits themselves are accepted
    assert!(design_node(0, &a, &c, &with(1.0, Some(1e-3), Some(vec![-1e-3, -1.0]))).is_ok());
    // n = 1: Hbar = [1], L = theta, Lam = (a - theta) / theta, not Hurwitz
    // for a > theta
    let e = design_node(
        4,
        &faer::mat![[5.0]],
        &faer::mat![[1.0]],
        &with(2.0, None, None),
    )
    .unwrap_err();
    match e {
        DesignError::NotHurwitz {
            node,
            theta,
            abscissa,
        } => {
            assert_eq!((node, theta), (4, 2.0));
            assert!((abscissa - 1.5).abs() < 1e-12, "{abscissa}");
        }
        other => panic!("{other:?}"),
    }
    let d = design_node(
        4,
        &faer::mat![[5.0]],
        &faer::mat![[1.0]],
        &with(6.0, None, None),
    )
    .unwrap();
    assert!((d.lam_abscissa + 1.0 / 6.0).abs() < 1e-12 && (d.error_abscissa + 1.0).abs() < 1e-12);
    // a multi-output node whose Riccati solution is refused: the error
    // passes through (an unobservable pair is caught before: Unobservable)
    let a2 = faer::mat![[1.0, 0.0], [0.0, 2.0]];
    let c2 = faer::mat![[1.0, 0.0], [1.0, 0.0]];
    assert_eq!(
        design_node(1, &a2, &c2, &with(2.0, None, None)).unwrap_err(),
        DesignError::Unobservable { node: 1 }
    );
}
