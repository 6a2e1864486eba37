//! LMIs through clarabel (feature `lmi`): agreement with the direct
//! solvers, infeasibility, and the three syntheses.
#![cfg(feature = "lmi")]

mod common;

use common::*;
use faer::Mat;
use observer_design::lmi::{
    lyapunov_certificate, observer_gain_lmi, structured_feedback, Lmi, LmiOutcome,
};
use observer_design::*;

#[test]
fn lyapunov_certificate_equals_the_direct_solution() {
    let mut r = rng(31);
    for n in [2usize, 4, 8] {
        let lam = stable(n, 0.5, &mut r);
        let gamma = 3.0;
        let (p, info) = lyapunov_certificate(&lam, gamma).unwrap();
        let p = p.expect("a Hurwitz matrix has a certificate");
        let q = Mat::<f64>::identity(n, n) * (2.0 * gamma);
        let (pd, _) =
            solve_lyapunov(lam.as_ref(), q.as_ref(), LyapunovMethod::BartelsStewart).unwrap();
        let rel = (&p - &pd).norm_l2() / pd.norm_l2();
        assert!(
            rel < 1e-5,
            "n={n}: LMI and Bartels–Stewart differ by {rel:e} ({info:?})"
        );
    }
}

#[test]
fn an_infeasible_lmi_is_reported_as_infeasible() {
    // P ⪰ I and P ⪯ -I
    let mut l = Lmi::new();
    let p = l.sym_var(3);
    let e = l.sym(&p);
    l.psd_at_least(&e, 1.0).unwrap();
    l.negative_definite(&e, 1.0).unwrap();
    let (out, _) = l.solve().unwrap();
    assert!(matches!(out, LmiOutcome::Infeasible { .. }), "{out:?}");
    // an unstable matrix has no Lyapunov certificate
    let lam = faer::mat![[1.0, 0.0], [0.0, -1.0]];
    let (p, _) = lyapunov_certificate(&lam, 1.0).unwrap();
    assert!(p.is_none());
}

#[test]
fn observer_gain_with_decay_rate_for_several_outputs() {
    let mut r = rng(32);
    let a = random(5, 5, &mut r);
    let c = random(2, 5, &mut r);
    for alpha in [1.0, 4.0] {
        let (l, info) = observer_gain_lmi(&a, &c, alpha).unwrap();
        let l = l.expect("observable pair: feasible");
        let s = spectral_abscissa((&a - &l * &c).as_ref());
        // the LMI holds to the interior-point tolerance at its boundary
        assert!(
            s <= -alpha * (1.0 - 1e-3),
            "alpha {alpha}: abscissa {s} ({info:?})"
        );
    }
    // an unobservable unstable mode: no gain exists
    let a = faer::mat![[1.0, 0.0], [0.0, -1.0]];
    let c = faer::mat![[0.0, 1.0]];
    assert!(observer_gain_lmi(&a, &c, 0.5).unwrap().0.is_none());
}

#[test]
fn structured_feedback_respects_the_network_and_stabilizes() {
    use cover_graph::{random_grid, PhysicalNetwork};
    let e = random_grid(6, 3.0, 2);
    let p = PhysicalNetwork::from_edges(6, &e, false).unwrap();
    let mut sys = microgrid_system(&p, &MicrogridParameters::random(6, 2)).unwrap();
    // make the plant unstable so that the feedback has work to do
    let mut blocks = sys.a_blocks().to_vec();
    for b in &mut blocks {
        if b.i == b.j {
            b.value[(1, 0)] += 2.0;
        }
    }
    sys = BlockSystem::new(2, 1, 1, blocks, sys.b_all().to_vec(), sys.c_all().to_vec()).unwrap();
    assert!(spectral_abscissa(sys.dense_a().as_ref()) > 0.0);
    let (k, info) = structured_feedback(&sys).unwrap();
    let k = k.expect("feasible");
    for b in &k {
        assert!(b.i == b.j || p.neighbors(b.i).contains(&(b.j as u32)));
    }
    let acl = sys.dense_a() + sys.dense_b() * dense_gain(&sys, &k);
    assert!(spectral_abscissa(acl.as_ref()) < 0.0, "{info:?}");
}
