//! The adaptive coupling of MODEL.md §4a: its right-hand side against the
//! fixed loop and an independent computation of the gain rates, its
//! Jacobian against finite differences, its runs and its design-file key.

use closed_loop::adaptive::{AdaptiveCoupling, AdaptiveLoop, AdaptiveOde};
use closed_loop::assembly::{ClosedLoop, LoopOde, LoopOptions};
use closed_loop::design_file::Design;
use closed_loop::integrate::{Bdf, OdeSystem};
use closed_loop::scenario::run_design;
use closed_loop::simulate::Status;
use rand::{Rng, SeedableRng};

fn fixture(name: &str) -> Design {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/scipy");
    Design::parse(&std::fs::read_to_string(dir.join(format!("{name}.json"))).unwrap()).unwrap()
}

fn options(d: &Design) -> LoopOptions {
    LoopOptions {
        saturation: d.saturation,
        coupling: d.coupling,
        leader_uses_applied_input: false,
    }
}

fn adaptive_loop(d: &Design, a: AdaptiveCoupling) -> AdaptiveLoop {
    AdaptiveLoop::new(&d.sys, &d.comm, &d.cover, &d.k, &d.gains, &options(d), a).unwrap()
}

fn random_state(dim: usize, scale: f64, seed: u64) -> Vec<f64> {
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..dim).map(|_| r.random_range(-scale..scale)).collect()
}

const FIXTURES: [&str; 3] = ["coupled12_theta5", "paper12_theta5", "full12_theta7"];

/// With every gain at the fixed `g`, the estimates' rates are those of the
/// fixed loop of MODEL.md §4 (the weights `Pt_i^{-1}` on the leader, the
/// identity on the followers, the signs of the consensus).
#[test]
fn with_every_gain_at_g_the_estimates_move_as_in_the_fixed_loop() {
    for name in FIXTURES {
        let d = fixture(name);
        let a = AdaptiveCoupling {
            kappa: 1.0,
            g0: d.coupling,
        };
        let al = adaptive_loop(&d, a);
        let cl = ClosedLoop::new(&d.sys, &d.comm, &d.cover, &d.k, &d.gains, &options(&d)).unwrap();
        assert_eq!(al.cl.dim(), cl.dim());
        for (seed, scale) in [(1, 1.0), (2, 20.0)] {
            let z = random_state(cl.dim(), scale, seed);
            let mut y = z.clone();
            y.resize(al.dim(), d.coupling);
            let (mut fixed, mut adaptive) = (vec![0.0; cl.dim()], vec![0.0; al.dim()]);
            LoopOde::new(&cl).rhs(0.0, &z, &mut fixed);
            AdaptiveOde::new(&al).rhs(0.0, &y, &mut adaptive);
            let scale = fixed.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (r, (a, f)) in adaptive.iter().zip(&fixed).enumerate() {
                assert!(
                    (a - f).abs() <= 1e-13 * scale,
                    "{name}: row {r}: {a} against the fixed loop's {f}"
                );
            }
        }
    }
}

/// `g_l^(p)' = kappa sum_{i in O_p} ||sum_{j in O_p} a_lj (x^_ji - x^_li)||^2`,
/// computed here from the state layout alone.
#[test]
fn the_gain_rates_are_kappa_times_each_members_disagreement() {
    for name in FIXTURES {
        let d = fixture(name);
        let kappa = 0.37;
        let al = adaptive_loop(&d, AdaptiveCoupling { kappa, g0: 0.0 });
        let cl = &al.cl;
        let n = cl.n;
        let y = random_state(al.dim(), 3.0, 5);
        let mut dy = vec![0.0; al.dim()];
        AdaptiveOde::new(&al).rhs(0.0, &y, &mut dy);
        let mut q = cl.dim();
        for (p, s) in cl.sets.iter().enumerate() {
            for &l in s {
                let mut sum = 0.0;
                for &i in s {
                    let own = cl.estimate_index(p, l, i).unwrap();
                    for c in 0..n {
                        let xi: f64 = d
                            .comm
                            .neighbors(l as usize)
                            .iter()
                            .filter(|j| s.contains(j))
                            .map(|&j| y[cl.estimate_index(p, j, i).unwrap() + c] - y[own + c])
                            .sum();
                        sum += xi * xi;
                    }
                }
                let want = kappa * sum;
                assert!(
                    (dy[q] - want).abs() <= 1e-12 * want.max(1.0),
                    "{name}: gain of agent {l} in set {p}: {} against {want}",
                    dy[q]
                );
                q += 1;
            }
        }
        assert_eq!(q, al.dim());
        assert_eq!(
            al.gain_count(),
            d.cover.sets().iter().map(Vec::len).sum::<usize>()
        );
    }
}

/// The Jacobian, gains included, against central differences of the
/// right-hand side; its pattern holds every entry the differences see.
#[test]
fn the_jacobian_is_the_derivative_of_the_right_hand_side() {
    let d = fixture("coupled12_theta5");
    let al = adaptive_loop(
        &d,
        AdaptiveCoupling {
            kappa: 2.5,
            g0: 0.0,
        },
    );
    let ode = AdaptiveOde::new(&al);
    let dim = ode.dim();
    let mut y = random_state(dim, 0.5, 9);
    for g in &mut y[al.cl.dim()..] {
        *g = g.abs() * 100.0;
    }
    let (cp, rows) = ode.jacobian_pattern();
    let (cp, rows) = (cp.to_vec(), rows.to_vec());
    let mut values = vec![0.0; rows.len()];
    ode.jacobian(0.0, &y, &mut values);
    let (mut plus, mut minus) = (vec![0.0; dim], vec![0.0; dim]);
    let mut checked = 0;
    for c in 0..dim {
        let h = 1e-6 * y[c].abs().max(1.0);
        let mut yp = y.clone();
        yp[c] += h;
        ode.rhs(0.0, &yp, &mut plus);
        yp[c] = y[c] - h;
        ode.rhs(0.0, &yp, &mut minus);
        let col = &rows[cp[c]..cp[c + 1]];
        for r in 0..dim {
            let fd = (plus[r] - minus[r]) / (2.0 * h);
            let exact = col.binary_search(&r).map_or(0.0, |k| values[cp[c] + k]);
            let tol = 1e-6 * (1.0 + fd.abs().max(exact.abs()));
            assert!(
                (fd - exact).abs() <= tol,
                "d f_{r} / d y_{c}: differences {fd}, Jacobian {exact}"
            );
            checked += usize::from(fd.abs() > 0.0);
        }
        assert!(
            col.binary_search(&c).is_ok(),
            "diagonal ({c}, {c}) in the pattern"
        );
    }
    assert!(checked > dim, "the differences saw {checked} non-zeros");
}

/// A vanishing rate from `g0 = g` keeps every gain at `g`: the run is the
/// fixed loop's, through a different integration path (no linear pieces).
#[test]
fn gains_that_do_not_adapt_give_the_fixed_run() {
    let mut d = fixture("coupled12_theta5");
    let fixed = run_design(&d, &Bdf::default(), 11).unwrap();
    d.adaptive = Some(AdaptiveCoupling {
        kappa: 1e-30,
        g0: d.coupling,
    });
    let adaptive = run_design(&d, &Bdf::default(), 11).unwrap();
    let (a, f) = (&adaptive.distributed, &fixed.distributed);
    assert_eq!(a.status, Status::Completed);
    assert!(
        (a.i_x - f.i_x).abs() <= 1e-6 * f.i_x,
        "I_xr {} against {}",
        a.i_x,
        f.i_x
    );
    for (xa, xf) in a.plant.iter().zip(&f.plant) {
        for (u, v) in xa.iter().zip(xf) {
            assert!((u - v).abs() <= 1e-5 * (1.0 + v.abs()), "{u} against {v}");
        }
    }
    assert_eq!(
        a.adaptive_gains.len(),
        adaptive_loop(&d, d.adaptive.unwrap()).gain_count()
    );
    for g in &a.adaptive_gains {
        assert!((g - d.coupling).abs() <= 1e-9 * d.coupling, "gain {g}");
    }
    assert!(f.adaptive_gains.is_empty());
}

/// From `g0 = 0`, the gains of the members that disagree grow, never fall,
/// and the estimates converge; the centralized reference is unchanged.
#[test]
fn gains_grow_from_zero_and_the_estimates_converge() {
    for name in ["coupled12_theta5", "paper12_theta5"] {
        let mut d = fixture(name);
        let fixed = run_design(&d, &Bdf::default(), 21).unwrap();
        d.adaptive = Some(AdaptiveCoupling {
            kappa: 10.0,
            g0: 0.0,
        });
        let run = run_design(&d, &Bdf::default(), 21).unwrap();
        let r = &run.distributed;
        assert_eq!(r.status, Status::Completed, "{name}");
        assert_eq!(
            run.centralized.i_x.to_bits(),
            fixed.centralized.i_x.to_bits()
        );
        assert!(r.adaptive_gains.iter().all(|&g| g >= 0.0));
        let grown = r.adaptive_gains.iter().filter(|&&g| g > 0.0).count();
        assert!(
            grown * 2 > r.adaptive_gains.len(),
            "{name}: {grown} gains grew"
        );
        let (e0, e1) = (r.observer_error[0], *r.observer_error.last().unwrap());
        assert!(e1 < 1e-3 * e0, "{name}: observer error {e0} -> {e1}");
        // a loop whose followers do not adapt (kappa tiny, g0 = 0) does not
        // converge as far: the adaptation is what does it
        d.adaptive = Some(AdaptiveCoupling {
            kappa: 1e-30,
            g0: 0.0,
        });
        let frozen = run_design(&d, &Bdf::default(), 21).unwrap();
        let e_frozen = *frozen.distributed.observer_error.last().unwrap();
        assert!(
            e_frozen > 10.0 * e1,
            "{name}: frozen {e_frozen}, adaptive {e1}"
        );
    }
}

#[test]
fn the_design_file_carries_the_adaptive_key() {
    let mut d = fixture("paper12_theta5");
    assert!(d.adaptive.is_none());
    d.adaptive = Some(AdaptiveCoupling {
        kappa: 0.5,
        g0: 3.0,
    });
    let json = d.to_json(&[]);
    assert_eq!(
        json["adaptive"],
        serde_json::json!({"kappa": 0.5, "g0": 3.0})
    );
    let back = Design::parse(&json.to_string()).unwrap();
    assert_eq!(back.adaptive, d.adaptive);
    let bad = |v: serde_json::Value| {
        let mut j = json.clone();
        j["adaptive"] = v;
        Design::parse(&j.to_string()).unwrap_err().to_string()
    };
    let e = bad(serde_json::json!({"kappa": 0.0}));
    assert!(
        e.contains("\"adaptive\".kappa") && e.contains("(0, 1e30]"),
        "{e}"
    );
    let e = bad(serde_json::json!({"kappa": 1.0, "g0": -1.0}));
    assert!(e.contains("\"adaptive\".g0"), "{e}");
    let e = bad(serde_json::json!({"g0": 1.0}));
    assert!(e.contains("\"adaptive\".kappa: missing"), "{e}");
    let e = bad(serde_json::json!({"kappa": 1.0, "rate": 2.0}));
    assert!(e.contains("\"adaptive\".rate: unknown key"), "{e}");
    let e = bad(serde_json::json!(2.0));
    assert!(e.contains("expected an object"), "{e}");
    let mut j = json.clone();
    j["adaptive"] = serde_json::json!({"kappa": 2.0});
    assert_eq!(
        Design::parse(&j.to_string()).unwrap().adaptive,
        Some(AdaptiveCoupling {
            kappa: 2.0,
            g0: 0.0
        })
    );
}

#[test]
fn the_parameters_parse_as_the_command_line_gives_them() {
    assert_eq!(
        AdaptiveCoupling::parse("2.5").unwrap(),
        AdaptiveCoupling {
            kappa: 2.5,
            g0: 0.0
        }
    );
    assert_eq!(
        AdaptiveCoupling::parse("1e3:40").unwrap(),
        AdaptiveCoupling {
            kappa: 1e3,
            g0: 40.0
        }
    );
    for bad in ["0", "-1", "x", "1:-2", "1:y", "nan", "1:inf", "1e31"] {
        assert!(AdaptiveCoupling::parse(bad).is_err(), "{bad}");
    }
}
