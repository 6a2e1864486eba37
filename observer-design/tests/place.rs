//! Pole placement and PBH tests.

mod common;

use common::*;
use observer_design::{
    check_controllable, check_observable, place, place_observer, place_with, spectral_abscissa,
    DesignError,
};

#[test]
fn places_real_and_complex_poles_for_moderate_n() {
    let mut r = rng(21);
    // SISO placement of many poles is ill-conditioned whatever the method:
    // scipy's place_poles on this family reaches a median relative pole error
    // of 3e-8 at n = 8, 7e-4 at n = 12 and 0.47 at n = 16.
    for &(n, tol) in &[
        (1usize, 1e-10),
        (2, 1e-10),
        (4, 1e-8),
        (8, 1e-6),
        (12, 5e-3),
    ] {
        let a = random(n, n, &mut r);
        let b = random(n, 1, &mut r);
        let mut poles: Vec<(f64, f64)> = Vec::new();
        let mut k = 0;
        while poles.len() < n {
            let re = -1.0 - 0.5 * k as f64;
            if poles.len() + 2 <= n && k % 2 == 1 {
                poles.push((re, 1.0));
                poles.push((re, -1.0));
            } else {
                poles.push((re, 0.0));
            }
            k += 1;
        }
        let p = place_with(a.as_ref(), b.as_ref(), &poles, tol).unwrap();
        assert!(p.max_error < tol, "n={n}: {p:?}");
    }
}

#[test]
fn observer_by_duality() {
    let a = faer::mat![[0.0, 1.0], [-3.0, -0.5]];
    let c = faer::mat![[1.0, 0.0]];
    let (l, info) = place_observer(a.as_ref(), c.as_ref(), &[(-10.0, 0.0), (-20.0, 0.0)]).unwrap();
    assert_eq!((l.nrows(), l.ncols()), (2, 1));
    assert!(info.max_pole_error < 1e-12);
    let acl = &a - &l * &c;
    assert!((spectral_abscissa(acl.as_ref()) + 10.0).abs() < 1e-9);
}

#[test]
fn uncontrollable_and_unobservable_are_named() {
    let a = faer::mat![[-1.0, 0.0], [0.0, 2.0]];
    let b = faer::mat![[1.0], [0.0]];
    match place(a.as_ref(), b.as_ref(), &[(-1.0, 0.0), (-2.0, 0.0)]).unwrap_err() {
        DesignError::Uncontrollable { property, mode, .. } => {
            assert_eq!(property, "controllable");
            assert!(mode.starts_with("2.0"), "{mode}");
        }
        e => panic!("{e}"),
    }
    assert!(check_controllable(a.as_ref(), b.as_ref()).is_err());
    let c = faer::mat![[0.0, 1.0]];
    match check_observable(a.as_ref(), c.as_ref()).unwrap_err() {
        DesignError::Uncontrollable { property, mode, .. } => {
            assert_eq!(property, "observable");
            assert!(mode.starts_with("-1.0"), "{mode}");
        }
        e => panic!("{e}"),
    }
    // conjugate missing
    assert!(matches!(
        place(
            a.as_ref(),
            faer::mat![[1.0], [1.0]].as_ref(),
            &[(-1.0, 1.0), (-2.0, 0.0)]
        )
        .unwrap_err(),
        DesignError::InvalidParameter(_)
    ));
}

// The property "place never returns wrong poles" (single and several
// inputs, checked with an independent eigenvalue solver) is in toolbox.rs.
