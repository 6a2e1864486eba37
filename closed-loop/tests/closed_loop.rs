//! The cover-based closed loop on small networks.

use closed_loop::assembly::{state_count, ClosedLoop, LoopOptions};
use closed_loop::design_file::Design;
use closed_loop::integrate::Bdf;
use closed_loop::scenario::{example, run_design, CoverKind};
use closed_loop::simulate::{simulate_loop, SimulationSettings, Status};

#[test]
fn high_gain_estimates_converge_and_x_r_tracks_x_c() {
    let sc = example(12, 0.85, CoverKind::Paper, 5).unwrap();
    let r = sc.run(15.0, &Bdf::default(), 101).unwrap();
    assert_eq!(r.distributed.status, Status::Completed);
    let e = &r.distributed.observer_error;
    assert!(e[0] > 1.0, "estimates start away from the state: {}", e[0]);
    assert!(
        *e.last().unwrap() < 1e-8,
        "final observer error {}",
        e.last().unwrap()
    );
    // x_r follows x_c: small steady-state error, and a smaller gap than at theta = 3
    let (xr, xc) = (
        r.distributed.plant.last().unwrap(),
        r.centralized.plant.last().unwrap(),
    );
    let ss = xr
        .iter()
        .zip(xc)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(ss < 1e-4, "steady-state error {ss}");
    let r3 = sc.run(3.0, &Bdf::default(), 101).unwrap();
    assert!(
        r.gap().abs() < r3.gap().abs(),
        "gap at 15: {}, at 3: {}",
        r.gap(),
        r3.gap()
    );
}

#[test]
fn the_full_cover_is_the_traditional_observer() {
    let sc = example(8, 0.85, CoverKind::Full, 2).unwrap();
    assert_eq!(sc.cover.sets().len(), 1);
    assert!(
        sc.cover.d_all().iter().all(|&d| d == 8),
        "every agent estimates all 8 nodes"
    );
    let cl = sc.assemble(10.0).unwrap();
    assert_eq!(cl.dim(), 2 * 8 + 2 * 8 * 8);
    // each agent's fused estimate of node j is its single estimate in the set
    for row in 0..cl.f.nrows() {
        let (s, e) = (cl.f.row_ptr()[row], cl.f.row_ptr()[row + 1]);
        assert_eq!(e - s, 1);
        assert!((cl.f.val()[s] - 1.0).abs() < 1e-15);
    }
    let r = sc.run(10.0, &Bdf::default(), 51).unwrap();
    assert_eq!(r.distributed.status, Status::Completed);
    assert!(*r.distributed.observer_error.last().unwrap() < 1e-8);
}

#[test]
fn fused_estimate_is_the_plain_average_over_the_sets() {
    let sc = example(30, 0.7, CoverKind::Paper, 4).unwrap();
    let cl = sc.assemble(5.0).unwrap();
    // row of F for (agent i, node j): one entry per set of P_i containing j,
    // each with weight 1 / count, pointing at x^_ij^(q)
    let mut checked = 0;
    let mut row = 0;
    for b in &sc.k {
        let (i, j) = (b.i, b.j);
        let sets: Vec<usize> = sc
            .cover
            .memberships(i)
            .iter()
            .map(|&q| q as usize)
            .filter(|&q| sc.cover.set(q).binary_search(&(j as u32)).is_ok())
            .collect();
        for c in 0..2 {
            let (s, e) = (cl.f.row_ptr()[row + c], cl.f.row_ptr()[row + c + 1]);
            let mut cols: Vec<usize> = cl.f.col()[s..e].iter().map(|&x| x as usize).collect();
            cols.sort_unstable();
            let mut want: Vec<usize> = sets
                .iter()
                .map(|&q| cl.estimate_index(q, i as u32, j as u32).unwrap() + c)
                .collect();
            want.sort_unstable();
            assert_eq!(cols, want, "agent {i}, node {j}");
            for v in &cl.f.val()[s..e] {
                assert!((v - 1.0 / sets.len() as f64).abs() < 1e-15);
            }
            if sets.len() > 1 {
                checked += 1;
            }
        }
        row += 2;
    }
    assert!(
        checked > 0,
        "no node held in several sets: the test would be vacuous"
    );
}

#[test]
fn saturation_is_active_early_and_inactive_later() {
    let sc = example(47, 0.85, CoverKind::Paper, 1).unwrap();
    let r = sc.run(15.0, &Bdf::default(), 201).unwrap();
    let d = &r.distributed;
    let (first, last) = d
        .saturation_span
        .expect("the peaking estimates must hit the clamp");
    assert!(
        first < 0.1,
        "the clamp is hit at the start (first at t = {first})"
    );
    assert!(
        last < 1.0,
        "no clamp is active once the estimates have converged (last at t = {last})"
    );
    let late = d
        .times
        .iter()
        .zip(&d.saturation_active)
        .any(|(&t, &a)| t >= 1.0 && a);
    assert!(!late);
}

/// MODEL.md §5's option: the leader uses the input it applies, `u_i`
/// (saturated), instead of `u^_ii`. Where no clamp is ever active the two
/// are the same signal, so the runs agree to rounding; with the clamps
/// active from the start (M = 1 against estimates starting at 2) they
/// differ, and both converge.
#[test]
fn leader_applied_input_option_changes_only_what_saturation_changes() {
    let sc = example(12, 0.85, CoverKind::Paper, 6).unwrap();
    let (d, _) = sc.design_file(7.0, None).unwrap();
    let s = SimulationSettings {
        t_end: 10.0,
        samples: 51,
        blowup: 1e6,
    };
    let run = |leader: bool, saturation: f64| {
        let opt = LoopOptions {
            saturation,
            coupling: d.coupling,
            leader_uses_applied_input: leader,
        };
        let cl = ClosedLoop::new(&d.sys, &d.comm, &d.cover, &d.k, &d.gains, &opt).unwrap();
        let z0 = cl.initial_state(&d.x0, &d.xhat0);
        let r = simulate_loop(&cl, &z0, &s, &Bdf::default()).unwrap();
        assert_eq!(r.status, Status::Completed);
        assert!(*r.observer_error.last().unwrap() < 1e-6);
        r
    };
    // never saturated: the same dynamics
    let (a, b) = (run(false, 1e9), run(true, 1e9));
    assert!(a.saturation_span.is_none() && b.saturation_span.is_none());
    assert!((a.i_x - b.i_x).abs() <= 1e-9 * a.i_x, "{} {}", a.i_x, b.i_x);
    for (x, y) in a.plant.iter().zip(&b.plant) {
        for (u, v) in x.iter().zip(y) {
            assert!((u - v).abs() <= 1e-7 * (1.0 + v.abs()), "{u} {v}");
        }
    }
    // saturated early: the leaders' estimates see another input
    let (a, b) = (run(false, 1.0), run(true, 1.0));
    assert!(a.saturation_span.is_some() && b.saturation_span.is_some());
    let diff = (a.i_x - b.i_x).abs();
    assert!(
        diff > 1e-6 * a.i_x,
        "the option must change the run: {diff:e}"
    );
    assert!(diff < 0.5 * a.i_x, "{} {}", a.i_x, b.i_x);
}

#[test]
fn design_file_round_trip_reproduces_the_run() {
    let sc = example(10, 0.85, CoverKind::Paper, 8).unwrap();
    let (d, extra) = sc.design_file(9.0, None).unwrap();
    let text = serde_json::to_string(&d.to_json(&extra)).unwrap();
    let back = Design::parse(&text).unwrap();
    let a = run_design(&d, &Bdf::default(), 21).unwrap();
    let b = run_design(&back, &Bdf::default(), 21).unwrap();
    assert!((a.distributed.i_x - b.distributed.i_x).abs() <= 1e-12 * a.distributed.i_x);
    assert_eq!(a.distributed.plant, b.distributed.plant);
}

fn broken(text: &str, f: impl Fn(&mut serde_json::Value)) -> String {
    let mut v: serde_json::Value = serde_json::from_str(text).unwrap();
    f(&mut v);
    Design::parse(&v.to_string()).unwrap_err().to_string()
}

#[test]
fn bad_design_files_name_the_key() {
    let sc = example(6, 0.85, CoverKind::Paper, 9).unwrap();
    let (d, extra) = sc.design_file(5.0, None).unwrap();
    let text = serde_json::to_string(&d.to_json(&extra)).unwrap();
    let e = broken(&text, |v| {
        v.as_object_mut().unwrap().remove("coupling");
    });
    assert_eq!(e, "key \"coupling\": missing");
    let e = broken(&text, |v| {
        v["A"][0]["value"] = serde_json::json!([[1.0, 2.0, 3.0], [0.0, 1.0, 2.0]])
    });
    assert!(
        e.starts_with("key \"A\"[0].value[0]: expected 2 columns"),
        "{e}"
    );
    let e = broken(&text, |v| v["x0"] = serde_json::json!([1.0]));
    assert!(e.starts_with("key \"x0\": expected 12 values"), "{e}");
    // the paths of single entries and of a block's fields
    let e = broken(&text, |v| {
        v["A"][1]["value"][1][0] = serde_json::json!(null)
    });
    assert!(
        e.starts_with("key \"A\"[1].value[1][0]: expected a number"),
        "{e}"
    );
    let e = broken(&text, |v| {
        v["A"][2].as_object_mut().unwrap().remove("j");
    });
    assert_eq!(e, "key \"A\"[2].j: missing");
    let e = broken(&text, |v| v["K"][0]["i"] = serde_json::json!(-1));
    assert!(
        e.starts_with("key \"K\"[0].i: expected a non-negative integer"),
        "{e}"
    );
    let e = broken(&text, |v| v["x0"][3] = serde_json::json!("x"));
    assert!(e.starts_with("key \"x0\"[3]: expected a number"), "{e}");
    let e = broken(&text, |v| v["B"][4] = serde_json::json!(7));
    assert!(e.starts_with("key \"B\"[4]: expected an array"), "{e}");
    // the optional drawing layout: one [x, y] in [0, 1]² per node
    let e = broken(&text, |v| v["layout"] = serde_json::json!([[0.5, 0.5]]));
    assert!(e.starts_with("key \"layout\": expected 6 positions"), "{e}");
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let pts: Vec<[f64; 2]> = (0..6)
        .map(|k| [k as f64 / 5.0, 1.0 - k as f64 / 5.0])
        .collect();
    v["layout"] = serde_json::json!(pts);
    let with = Design::parse(&v.to_string()).unwrap();
    let want: Vec<(f64, f64)> = pts.iter().map(|p| (p[0], p[1])).collect();
    assert_eq!(with.layout.as_deref(), Some(&want[..]));
    let again = Design::parse(&with.to_json(&[]).to_string()).unwrap();
    assert_eq!(again.layout, with.layout);
    assert_eq!(Design::parse(&text).unwrap().layout, None);
    let e = broken(&text, |v| {
        let mut l = vec![serde_json::json!([0.5, 0.5]); 6];
        l[4] = serde_json::json!([0.5, 1.5]);
        v["layout"] = serde_json::json!(l);
    });
    assert!(
        e.starts_with("key \"layout\"[4][1]: 1.5 is outside [0, 1]"),
        "{e}"
    );
    let e = broken(&text, |v| {
        let mut l = vec![serde_json::json!([0.5, 0.5]); 6];
        l[2] = serde_json::json!([0.5]);
        v["layout"] = serde_json::json!(l);
    });
    assert!(
        e.starts_with("key \"layout\"[2]: expected [x, y], got 1 values"),
        "{e}"
    );
    // a repeated key inside a block, not only at the top
    let dup = text.replacen("\"i\":", "\"i\":0,\"i\":", 1);
    assert_ne!(dup, text);
    let e = Design::parse(&dup).unwrap_err().to_string();
    assert!(e.contains("the key \"i\" appears twice"), "{e}");
    let e = broken(&text, |v| v["L"][2][1][0] = serde_json::json!("big"));
    assert!(
        e.starts_with("key \"L\"[2][1][0]: expected a number"),
        "{e}"
    );
    let e = broken(&text, |v| {
        v["cover"] = serde_json::json!([[0], [1], [2], [3], [4], [5]])
    });
    assert!(
        e.starts_with("key \"cover\": not valid for the networks"),
        "{e}"
    );
    let e = broken(&text, |v| v["format"] = serde_json::json!("other/2"));
    assert!(e.starts_with("key \"format\""), "{e}");
    let e = broken(&text, |v| v["comm_edges"] = serde_json::json!([[0, 1]]));
    assert!(
        e.starts_with("key \"comm_edges\": the communication network is not connected"),
        "{e}"
    );
    let err = Design::parse("{\"format\": \"cbdo-design/1\", \"nodes\": 1e999}")
        .unwrap_err()
        .to_string();
    assert!(err.contains("(file)") || err.contains("nodes"), "{err}");
}

/// The passes of a large loop split over a team of threads give the same
/// bits as one thread: products by rows, block solves by blocks, sums by
/// fixed chunks or blocks added in order.
#[test]
fn a_team_of_threads_gives_the_same_bits_as_one_thread() {
    let sc = example(400, 0.85, CoverKind::Paper, 3).unwrap();
    let cl = sc.assemble(15.0).unwrap();
    let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
    let s = SimulationSettings {
        t_end: 0.3,
        samples: 7,
        ..Default::default()
    };
    let run = |threads| {
        closed_loop::team::scope_with(threads, || {
            simulate_loop(&cl, &z0, &s, &Bdf::default()).unwrap()
        })
    };
    let (one, mut two) = (run(1), run(2));
    assert_eq!(one.stats.threads, 1);
    assert_eq!(two.stats.threads, 2);
    assert!(one.stats.steps > 100, "{:?}", one.stats);
    two.stats.threads = 1;
    assert_eq!(one, two);
}

/// The observer error is the sum over every estimate `x^_li^(p)` of its
/// squared distance to `x_i`, with the same bits on one thread and on a
/// team of two (the 100-node loop's estimates span two chunks).
#[test]
fn the_observer_error_sums_every_estimate() {
    let sc = example(100, 0.85, CoverKind::Paper, 1).unwrap();
    let cl = sc.assemble(15.0).unwrap();
    assert!(cl.dim() - cl.plant_dim() > closed_loop::team::CHUNK);
    let z: Vec<f64> = (0..cl.dim()).map(|k| (k as f64 * 0.37).sin()).collect();
    let n = cl.n;
    let mut direct = 0.0;
    let mut count = 0;
    for (p, set) in cl.sets.iter().enumerate() {
        for &l in set {
            for &i in set {
                let e = cl.estimate_index(p, l, i).unwrap();
                for c in 0..n {
                    let d = z[e + c] - z[i as usize * n + c];
                    direct += d * d;
                }
                count += n;
            }
        }
    }
    assert_eq!(count, cl.dim() - cl.plant_dim(), "every estimate once");
    let one = closed_loop::team::scope_with(1, || cl.observer_error_sq(&z));
    let two = closed_loop::team::scope_with(2, || cl.observer_error_sq(&z));
    assert_eq!(one.to_bits(), two.to_bits());
    assert!((one - direct).abs() <= 1e-12 * direct, "{one} vs {direct}");
    // the plant at its own estimates: no error
    let zero = cl.initial_state(&z[..cl.plant_dim()], &z[..cl.plant_dim()]);
    assert_eq!(cl.observer_error_sq(&zero).to_bits(), 0.0f64.to_bits());
}

/// The size known before assembly is the assembled loop's, for the cover
/// and for the traditional observer.
#[test]
fn state_count_before_assembly_is_the_assembled_dimension() {
    for kind in [CoverKind::Paper, CoverKind::Full] {
        let sc = example(12, 0.85, kind, 5).unwrap();
        let cl = sc.assemble(5.0).unwrap();
        assert_eq!(state_count(&sc.sys, &sc.cover), cl.dim());
    }
}

/// `ClosedLoop::new` refuses, naming what is wrong, what the design-file
/// reader would also refuse (a library user can call it directly): gain
/// blocks of the wrong size or index, an untruncated gain, leader gains of
/// the wrong shape, sizes that disagree, a cover without a leader's
/// physical neighbour.
#[test]
fn the_assembly_refuses_inconsistent_input() {
    use closed_loop::assembly::AssemblyError;
    use observer_design::faer::Mat;
    let sc = example(8, 0.85, CoverKind::Paper, 3).unwrap();
    let (d, _) = sc.design_file(5.0, None).unwrap();
    let opt = LoopOptions {
        saturation: d.saturation,
        coupling: d.coupling,
        leader_uses_applied_input: false,
    };
    let build = |k: &[observer_design::Block], gains: &[closed_loop::assembly::LeaderGains]| {
        ClosedLoop::new(&d.sys, &d.comm, &d.cover, k, gains, &opt).map(|_| ())
    };
    assert_eq!(build(&d.k, &d.gains), Ok(()));
    let mismatch = |r: Result<(), AssemblyError>, what: &str| match r {
        Err(AssemblyError::Mismatch(m)) => assert!(m.contains(what), "{m}"),
        other => panic!("expected a mismatch about {what}, got {other:?}"),
    };
    // each dimension of a gain block on its own
    for (rows, cols) in [(2, 2), (1, 3), (1, 1)] {
        let mut k = d.k.clone();
        k[0].value = Mat::zeros(rows, cols);
        mismatch(build(&k, &d.gains), "wrong size or index");
    }
    for (i, j) in [(8, 0), (0, 8)] {
        let mut k = d.k.clone();
        k[0].i = i;
        k[0].j = j;
        mismatch(build(&k, &d.gains), "wrong size or index");
    }
    // a gain on a node that is not a physical neighbour
    let phys = d.sys.physical_network();
    let far = (1..8)
        .find(|&j| phys.neighbors(0).binary_search(&(j as u32)).is_err())
        .unwrap();
    let mut k = d.k.clone();
    k.push(observer_design::Block {
        i: 0,
        j: far,
        value: Mat::from_fn(1, 2, |_, _| 1.0),
    });
    assert_eq!(
        build(&k, &d.gains),
        Err(AssemblyError::NotTruncated { i: 0, j: far })
    );
    // each dimension of the leader gains on its own
    for (l, pt) in [
        ((3, 1), (2, 2)),
        ((2, 2), (2, 2)),
        ((2, 1), (3, 2)),
        ((2, 1), (2, 3)),
    ] {
        let mut g = d.gains.clone();
        g[5].l = Mat::zeros(l.0, l.1);
        g[5].pt_inv = Mat::zeros(pt.0, pt.1);
        mismatch(build(&d.k, &g), "node 5: L_i must be 2x1");
    }
    mismatch(build(&d.k, &d.gains[..7]), "design 7");
    // a cover whose sets do not hold a leader's physical neighbour
    let j = phys.neighbors(0)[0] as usize;
    let sets: Vec<Vec<u32>> = (0..8u32).map(|v| vec![v]).collect();
    let cover = cover_solver::Cover::from_sets(8, sets).unwrap();
    let r = ClosedLoop::new(&d.sys, &d.comm, &cover, &d.k, &d.gains, &opt).map(|_| ());
    match r {
        Err(AssemblyError::InvalidCover(m)) => {
            assert!(m.contains("needs") || m.contains(&j.to_string()), "{m}")
        }
        other => panic!("{other:?}"),
    }
}
