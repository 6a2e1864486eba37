//! Scaling harness.
//!
//! * `scaling cover [--max N]`: the whole cover pipeline (parse, solve,
//!   validate, Pareto check, statistics, JSON) for N = 10^2 ... 10^5, with
//!   the growth exponent fitted on a log-log scale;
//! * `scaling cover-python [--rounds R] [--pair P.csv C.csv]...`: `cbdo
//!   cover` (whole process, `target/release/cbdo`) against the plain-Python
//!   reference of MODEL.md §3 (`python/cover_reference.py`) on the shipped
//!   case1354pegase and ACTIVSg25k and on any further pairs, alternating
//!   runs, best and median, and the solve alone on both sides; the two
//!   covers are asserted equal (and the reference's equal to the shipped
//!   expected cover);
//! * `scaling simulate [--max N] [--scipy] [--method bdf]`: the paper's example at
//!   theta = 15 (10 s) for N = 47, 100, 300, 1000, 3000, 10000 (and
//!   30000, 100000 with `--max 100000`): states, time per simulated
//!   second, peak memory (each case in a child process),
//!   the traditional observer where it fits, and with `--scipy` scipy's
//!   Radau with the exact sparse Jacobian on the same design files, side
//!   by side, at 47, 300 and 1000 nodes (needs python3 with numpy and
//!   scipy); it integrates as `cbdo simulate` does by default, by the
//!   exponential spans (`closed_loop::expo`), and `--method bdf` by the
//!   BDF alone.
//!
//! * `scaling expo [--max N]`: the exponential integrator of linear
//!   pieces (`closed_loop::expo`) against the BDF at 12, 47, 300 (and
//!   1000) nodes, alternating: time, steps, solves, factorisations,
//!   spans, and both errors against a BDF at rtol 1e-12;
//! * `scaling expo-sweep [--max N]`: the same comparison over a family of
//!   loops (12, 47 and 300 nodes; theta 2, 5, 15, 50; three seeds; the
//!   paper's, the pair-merge and the traditional cover; the decoupling and
//!   the LQR controller), with the worst and the median time ratio.
//!
//! * `scaling precision [--max N] [--method bdf]`: work against accuracy
//!   for N = 47 and 1000 — cbdo (by default the exponential spans; the BDF
//!   alone with `--method bdf`) and scipy's Radau each at several tolerances, their
//!   errors against a tight reference (cbdo's BDF at rtol 1e-12) at 1,001
//!   times, and the time ratio at equal accuracy (cbdo's time interpolated,
//!   log-log, at each scipy run's error). Each round runs every cbdo
//!   tolerance, then every scipy one (five rounds at 47 nodes, three at
//!   1,000); the ratios are taken within each round and reported as the
//!   median and range over the rounds. Needs python3 with numpy and scipy.
//!
//! * `scaling dense [--max n] [--scipy]`: dense Lyapunov and Riccati
//!   solves at n = 200, 500, 1000, side by side with scipy's
//!   `solve_continuous_lyapunov` / `solve_continuous_are` on the same
//!   matrices (`python/scipy_dense.py`).
//!
//! * `scaling design [--max N]`: per-node design and localized LQR for
//!   N = 1000, 10000; localized against exact LQR; with `--features lmi`
//!   the structured-feedback LMI's time against N.
//!
//! * `scaling quality [--max N] [--svg PATH]`: mean observer dimension
//!   against S_pc for every cover strategy and the bounds on random
//!   networks of N nodes (default 200); `docs/cover-quality.svg` is its
//!   plot.
//!
//! * `scaling runtime [--max N]`: the agent runtime (MODEL.md §9) on the
//!   paper's example at theta = 15, h = 1 ms, 10 s (10,000 samples), for
//!   N = 47, 300, 1000: in-process time, samples per second, real-time
//!   factor, memory and bytes per agent; the traditional observer's
//!   bandwidth beside the cover's (run at 47 nodes, counted at the others:
//!   its agents would hold N n states each); and, where
//!   `target/release/cbdo` is built, the same 47-node run over Zenoh in 3
//!   agent processes, side by side with the in-process one.
//!
//! * `scaling threads [--max N]`: the integration's passes on one thread,
//!   on `closed_loop::team` and on rayon's pool, for N = 47, 1000, 10000,
//!   alternating runs, the same bits asserted;
//! * `scaling wide [--max N] [--rounds R]`: the integration with the loops
//!   compiled with AVX2 (`closed_loop::wide`) against the x86-64 baseline
//!   ones, alternating in one process for N = 47, 300, 1000, the same bits
//!   asserted.
//!
//! The harness, like `cbdo`, starts itself again with its heap on
//! transparent huge pages (`closed_loop::memory`); the cases it runs
//! inherit that. scipy runs in the environment the harness was started
//! in, as a user runs it; `--scipy-huge-pages` gives it the same heap
//! setting as cbdo (it gains more from it than cbdo does).
//!
//! Run with `cargo run --release -p bench-suite --bin scaling -- simulate`.

use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use bench_suite::{cover_pipeline, grid_texts};

fn fit_exponent(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (sx, sy) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), &(x, y)| (a + x.ln(), b + y.ln()));
    let (mx, my) = (sx / n, sy / n);
    let (num, den) = points.iter().fold((0.0, 0.0), |(a, b), &(x, y)| {
        (a + (x.ln() - mx) * (y.ln() - my), b + (x.ln() - mx).powi(2))
    });
    num / den
}

fn time_best(reps: usize, mut f: impl FnMut()) -> f64 {
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// The loop simulated `reps` times: the best time and the last result.
fn simulate_best(
    cl: &closed_loop::assembly::ClosedLoop,
    z0: &[f64],
    s: &closed_loop::simulate::SimulationSettings,
    integ: &dyn closed_loop::integrate::Integrator,
    reps: usize,
) -> (f64, closed_loop::simulate::SimulationResult) {
    let mut last = None;
    let t = time_best(reps, || {
        last = Some(closed_loop::simulate::simulate_loop(cl, z0, s, integ).expect("simulates"));
    });
    (t, last.expect("ran"))
}

fn cover(max: usize) {
    println!("cover pipeline (parse, solve, validate, Pareto check, stats, JSON), S_pc = 0.85, mean degree 3");
    println!("{:>9} {:>12}", "N", "best [ms]");
    let mut pts = Vec::new();
    let mut n = 100;
    while n <= max {
        let (p, c) = grid_texts(n, 0.85, 1);
        let reps = if n >= 100_000 { 5 } else { 20 };
        let t = time_best(reps, || {
            std::hint::black_box(cover_pipeline(&p, &c));
        });
        println!("{n:>9} {:>12.3}", t * 1e3);
        pts.push((n as f64, t));
        n *= 10;
    }
    let tail: Vec<(f64, f64)> = pts.iter().copied().filter(|p| p.0 >= 1000.0).collect();
    println!("growth exponent (N >= 1000): {:.2}", fit_exponent(&tail));
}

/// The wall time of one process run, or `None` if it failed.
fn wall(cmd: &mut Command) -> Option<(f64, Vec<u8>)> {
    let t = Instant::now();
    let out = cmd.output().ok()?;
    let s = t.elapsed().as_secs_f64();
    if !out.status.success() {
        eprintln!("{cmd:?} failed: {}", String::from_utf8_lossy(&out.stderr));
        return None;
    }
    Some((s, out.stdout))
}

/// `cbdo cover` against the plain-Python reference of MODEL.md §3
/// (`python/cover_reference.py`) on the same pairs, alternating runs of
/// the two whole processes, and the solve alone (in-process on both
/// sides). The cover sets of the two must be equal, and the reference's
/// must equal the shipped expected cover where there is one.
fn cover_python(args: &[String]) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let exe = root.join("target/release/cbdo");
    if !exe.exists() {
        eprintln!("error: build `cargo build --release -p cbdo` first");
        std::process::exit(2);
    }
    let script = root.join("bench-suite/python/cover_reference.py");
    let rounds: usize = args
        .iter()
        .position(|a| a == "--rounds")
        .and_then(|k| args.get(k + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(10);
    let grids = root.join("data/grids");
    let mut pairs: Vec<(String, String, String)> = ["case1354pegase", "ACTIVSg25k"]
        .iter()
        .map(|g| {
            let f = |e: &str| grids.join(format!("{g}{e}")).display().to_string();
            (g.to_string(), f(".csv"), f(".comm.csv"))
        })
        .collect();
    for (k, a) in args.iter().enumerate() {
        if a == "--pair" {
            if let (Some(p), Some(c)) = (args.get(k + 1), args.get(k + 2)) {
                pairs.push((p.clone(), p.clone(), c.clone()));
            }
        }
    }
    let dir = std::env::temp_dir().join(format!("cbdo-cover-python-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let (ours, theirs) = (dir.join("cbdo.json"), dir.join("python.json"));
    println!("cbdo cover against the plain-Python reference (bench-suite/python/cover_reference.py), {rounds} alternating rounds");
    println!(
        "{:>16} {:>8} {:>22} {:>22} {:>14} {:>20} {:>9}",
        "grid",
        "nodes",
        "cbdo best/med [ms]",
        "python best/med [ms]",
        "ratio b/m",
        "solve cbdo/py [ms]",
        "ratio"
    );
    for (name, p, c) in &pairs {
        let (mut tc, mut tp, mut sp) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..rounds {
            let Some((t, _)) = wall(
                Command::new(&exe)
                    .args(["cover", "--physical", p, "--comm", c, "--json"])
                    .arg(&ours),
            ) else {
                break;
            };
            tc.push(t);
            let Some((t, out)) = wall(python().arg(&script).args([p, c, "--out"]).arg(&theirs))
            else {
                break;
            };
            tp.push(t);
            let v: serde_json::Value = serde_json::from_slice(&out).unwrap_or_default();
            sp.push(v["solve_s"].as_f64().unwrap_or(f64::NAN));
        }
        if tc.len() < rounds || tp.len() < rounds {
            continue;
        }
        let read = |f: &std::path::Path| -> serde_json::Value {
            serde_json::from_str(&std::fs::read_to_string(f).unwrap_or_default())
                .unwrap_or_default()
        };
        let (a, b) = (read(&ours), read(&theirs));
        assert_eq!(
            a["sets"], b["sets"],
            "{name}: cbdo and the reference differ"
        );
        let expected = std::path::Path::new(c).with_file_name(format!("{name}.cover.json"));
        if expected.exists() {
            let e = read(&expected);
            for key in ["sets", "phase1_sets", "merge_log", "pareto_moves", "d"] {
                assert_eq!(
                    b[key], e[key],
                    "{name}: the reference's {key} is not the shipped one"
                );
            }
        }
        // the solve alone, in-process: parse once, then the paper's strategy
        let text = |f: &str| std::fs::read_to_string(f).expect("readable");
        let (pn, cn) = bench_suite::parse_networks(&text(p), &text(c));
        let n = pn.nodes();
        let problem = cover_solver::CoverProblem::new(&pn, &cn).expect("valid");
        use cover_solver::CoverStrategy;
        let solve = time_best(rounds, || {
            std::hint::black_box(
                cover_solver::PaperGreedy::default()
                    .solve(&problem)
                    .expect("solves"),
            );
        });
        let (bc, bp, bs) = (
            tc.iter().copied().fold(f64::INFINITY, f64::min),
            tp.iter().copied().fold(f64::INFINITY, f64::min),
            sp.iter().copied().fold(f64::INFINITY, f64::min),
        );
        let (mc, mp) = (median(&tc), median(&tp));
        println!(
            "{:>16} {:>8} {:>10.1} / {:>9.1} {:>10.0} / {:>9.0} {:>6.0}x/{:>5.0}x {:>9.2} / {:>8.1} {:>8.0}x",
            name,
            n,
            bc * 1e3,
            mc * 1e3,
            bp * 1e3,
            mp * 1e3,
            bp / bc,
            mp / mc,
            solve * 1e3,
            bs * 1e3,
            bs / solve
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Peak resident memory of this process in MiB (Linux `VmHWM`).
fn peak_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| {
                l.split_whitespace()
                    .nth(1)
                    .and_then(|v| v.parse::<f64>().ok())
            })
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// The integration's passes on one thread, on the crate's team, and on
/// rayon's pool (`team::scope_rayon`), each with as many threads as the
/// rayon pool (`RAYON_NUM_THREADS`), on the paper's example at theta = 15.
/// The runs alternate (serial, team, rayon, serial, ...) so that the
/// machine's load falls on all alike; the best of each is reported, and
/// the three must give the same bits.
fn threads(max: usize) {
    use closed_loop::integrate::Bdf;
    use closed_loop::scenario::{example, CoverKind};
    use closed_loop::team;
    let pool = rayon::current_num_threads();
    println!("threads: one, the team ({pool}), rayon's pool ({pool}); paper's example, theta = 15, best of the alternating runs");
    println!(
        "{:>7} {:>8} {:>5} {:>11} {:>11} {:>11} {:>12} {:>12}",
        "N", "states", "reps", "one [ms]", "team [ms]", "rayon [ms]", "one/team", "rayon/team"
    );
    for nodes in [47usize, 1_000, 10_000] {
        if nodes > max {
            break;
        }
        let sc = example(nodes, 0.85, CoverKind::Paper, 1).expect("example builds");
        let cl = sc.assemble(15.0).expect("the example assembles");
        let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
        let s = closed_loop::simulate::SimulationSettings::default();
        let bdf = Bdf::default();
        let reps = match nodes {
            ..=100 => 15,
            101..=2_000 => 5,
            _ => 2,
        };
        let mut best = [f64::INFINITY; 3];
        let mut results = [None, None, None];
        for _ in 0..reps {
            for (mode, b) in best.iter_mut().enumerate() {
                let go = || closed_loop::simulate::simulate_loop(&cl, &z0, &s, &bdf);
                let t = Instant::now();
                let r = match mode {
                    0 => team::scope_with(1, go),
                    1 => team::scope_with(pool, go),
                    _ => team::scope_rayon(go),
                }
                .expect("simulates");
                *b = b.min(t.elapsed().as_secs_f64());
                results[mode] = Some(r);
            }
        }
        let bits = |r: &Option<closed_loop::simulate::SimulationResult>| {
            let r = r.as_ref().expect("ran");
            let last = r.plant.last().expect("a sample");
            (
                r.i_x.to_bits(),
                r.stats.steps,
                last.iter().map(|v| v.to_bits()).collect::<Vec<u64>>(),
            )
        };
        assert!(
            bits(&results[0]) == bits(&results[1]) && bits(&results[1]) == bits(&results[2]),
            "the three runs differ at N = {nodes}"
        );
        println!(
            "{nodes:>7} {:>8} {reps:>5} {:>11.1} {:>11.1} {:>11.1} {:>12.2} {:>12.2}",
            cl.dim(),
            best[0] * 1e3,
            best[1] * 1e3,
            best[2] * 1e3,
            best[0] / best[1],
            best[2] / best[1]
        );
    }
}

/// One case in this process: prints a JSON line.
fn simulate_one(nodes: usize, full: bool, reps: usize, design_out: Option<&str>) {
    use closed_loop::integrate::Bdf;
    use closed_loop::scenario::{example, CoverKind};
    let kind = if full {
        CoverKind::Full
    } else {
        CoverKind::Paper
    };
    let sc = example(nodes, 0.85, kind, 1).expect("example builds");
    if let Some(path) = design_out {
        let (d, extra) = sc.design_file(15.0, None).expect("design");
        std::fs::write(path, d.to_json(&extra).to_string()).expect("write design");
    }
    let t0 = Instant::now();
    let cl = sc.assemble(15.0).expect("the example assembles");
    let t_build = t0.elapsed().as_secs_f64();
    let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
    let s = closed_loop::simulate::SimulationSettings::default();
    let (bdf, ex) = (Bdf::default(), closed_loop::expo::PiecewiseExp::default());
    let integ: &dyn closed_loop::integrate::Integrator = if EXP.load(Ordering::Relaxed) {
        &ex
    } else {
        &bdf
    };
    let (t, r) = simulate_best(&cl, &z0, &s, integ, reps);
    println!(
        "{{\"nodes\": {nodes}, \"full\": {full}, \"states\": {}, \"nnz\": {}, \"build_s\": {t_build}, \"simulate_s\": {t}, \"steps\": {}, \"rejected\": {}, \"rhs\": {}, \"jacobians\": {}, \"factorizations\": {}, \"solves\": {}, \"I_xr\": {}, \"peak_mib\": {}}}",
        cl.dim(),
        cl.m.nnz(),
        r.stats.steps,
        r.stats.rejected,
        r.stats.rhs_evaluations,
        r.stats.jacobian_evaluations,
        r.stats.factorizations,
        r.stats.solves,
        r.i_x,
        peak_mib()
    );
}

/// The exponential integrator of linear pieces (`closed_loop::expo`)
/// against the BDF, alternating, with both errors against a BDF at rtol
/// 1e-12: time (best of five), solves, factorisations, spans.
/// The BDF and the exponential spans on one loop, `reps` alternating runs
/// each: per method the best time, the last run's statistics and its
/// errors (plant, relative to the largest state; `I_x`, relative) against
/// a BDF at rtol 1e-12.
fn expo_compare(
    cl: &closed_loop::assembly::ClosedLoop,
    z0: &[f64],
    reps: usize,
) -> [(f64, closed_loop::integrate::IntegrationStats, f64, f64); 2] {
    use closed_loop::expo::PiecewiseExp;
    use closed_loop::integrate::{Bdf, Integrator};
    use closed_loop::simulate::{simulate_loop, SimulationSettings};
    let s = SimulationSettings::default();
    let tight = Bdf {
        rtol: 1e-12,
        atol: 1e-14,
        ..Bdf::default()
    };
    let re = simulate_loop(cl, z0, &s, &tight).expect("simulates");
    let big = re
        .plant
        .iter()
        .flatten()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let (bdf, ex) = (Bdf::default(), PiecewiseExp::default());
    let methods: [&dyn Integrator; 2] = [&bdf, &ex];
    let mut best = [f64::INFINITY; 2];
    let mut last = [None, None];
    for _ in 0..reps {
        for (k, integ) in methods.iter().enumerate() {
            let t0 = Instant::now();
            let r = simulate_loop(cl, z0, &s, *integ).expect("simulates");
            best[k] = best[k].min(t0.elapsed().as_secs_f64());
            last[k] = Some(r);
        }
    }
    std::array::from_fn(|k| {
        let r = last[k].take().expect("ran");
        let e = r
            .plant
            .iter()
            .zip(&re.plant)
            .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
            .fold(0.0f64, f64::max);
        (best[k], r.stats, e / big, (r.i_x - re.i_x).abs() / re.i_x)
    })
}

fn expo(max: usize) {
    use closed_loop::scenario::{example, CoverKind};
    println!("the paper's example at theta = 15, 10 s, rtol 1e-8: the BDF and the exponential spans (best of 5, alternating)");
    println!(
        "{:>6} {:>8} {:>6} {:>10} {:>7} {:>7} {:>6} {:>6} {:>10} {:>10}",
        "N",
        "states",
        "method",
        "time [ms]",
        "steps",
        "solves",
        "LUs",
        "spans",
        "plant err",
        "I_x err"
    );
    for &n in [12usize, 47, 300, 1000].iter().filter(|&&n| n <= max) {
        let sc = example(n, 0.85, CoverKind::Paper, 1).expect("example builds");
        let cl = sc.assemble(15.0).expect("the example assembles");
        let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
        let runs = expo_compare(&cl, &z0, 5);
        for (name, (t, st, e, ix)) in ["bdf", "exp"].iter().zip(runs) {
            println!(
                "{:>6} {:>8} {:>6} {:>10.2} {:>7} {:>7} {:>6} {:>6} {:>10.2e} {:>10.2e}",
                n,
                cl.dim(),
                name,
                t * 1e3,
                st.steps,
                st.solves,
                st.factorizations,
                st.spans,
                e,
                ix
            );
        }
    }
}

/// The exponential spans against the BDF over a family of loops: the
/// paper's example at several sizes, gains, seeds, covers and controllers
/// (best of 3 alternating runs each), with the errors of both against a
/// BDF at rtol 1e-12 and the time ratio; the worst and the median ratio
/// and the worst error ratio at the end.
fn expo_sweep(max: usize) {
    use closed_loop::scenario::{example, Controller, CoverKind};
    println!("the BDF and the exponential spans over a family of loops (rtol 1e-8, 10 s, best of 3 alternating)");
    println!(
        "{:>5} {:>5} {:>4} {:>10} {:>12} {:>7} {:>9} {:>9} {:>6} {:>10} {:>10} {:>10} {:>10}",
        "N",
        "theta",
        "seed",
        "cover",
        "controller",
        "states",
        "bdf [ms]",
        "exp [ms]",
        "ratio",
        "bdf plant",
        "exp plant",
        "bdf I_x",
        "exp I_x"
    );
    let covers = [
        ("paper", CoverKind::Paper),
        ("pair-merge", CoverKind::PairMerge),
        ("full", CoverKind::Full),
    ];
    let controllers = [
        ("decoupling", Controller::Decoupling),
        ("lqr", Controller::Lqr { q: 1.0, r: 1.0 }),
    ];
    let mut ratios = Vec::new();
    let mut worst_err: f64 = 0.0;
    for &n in [12usize, 47, 300].iter().filter(|&&n| n <= max) {
        for &theta in &[2.0, 5.0, 15.0, 50.0] {
            for seed in 1..=3u64 {
                for (cname, cover) in covers {
                    if matches!(cover, CoverKind::Full) && n > 47
                        || seed > 1 && !matches!(cover, CoverKind::Paper)
                    {
                        continue;
                    }
                    for (kname, controller) in controllers {
                        if seed > 1 && !matches!(controller, Controller::Decoupling) {
                            continue;
                        }
                        let mut sc = example(n, 0.85, cover, seed).expect("example builds");
                        if sc.use_controller(controller).is_err() {
                            continue;
                        }
                        let cl = sc.assemble(theta).expect("the example assembles");
                        let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
                        let [b, x] = expo_compare(&cl, &z0, 3);
                        let ratio = b.0 / x.0;
                        ratios.push(ratio);
                        // how much larger the spans' errors are than the BDF's (at least 1e-12 each)
                        worst_err = worst_err
                            .max(x.2.max(1e-12) / b.2.max(1e-12))
                            .max(x.3.max(1e-12) / b.3.max(1e-12));
                        println!(
                            "{:>5} {:>5} {:>4} {:>10} {:>12} {:>7} {:>9.2} {:>9.2} {:>6.2} {:>10.1e} {:>10.1e} {:>10.1e} {:>10.1e}",
                            n, theta, seed, cname, kname, cl.dim(), b.0 * 1e3, x.0 * 1e3, ratio, b.2, x.2, b.3, x.3
                        );
                    }
                }
            }
        }
    }
    ratios.sort_by(f64::total_cmp);
    println!(
        "{} loops: time ratio bdf / exp worst {:.2}, median {:.2}, best {:.2}; the spans' errors at most {:.1} times the BDF's",
        ratios.len(),
        ratios[0],
        median(&ratios),
        ratios[ratios.len() - 1],
        worst_err
    );
}

/// The integration with the AVX2 loops (`closed_loop::wide`) against the
/// baseline ones, alternating in one process: `rounds` rounds of the best
/// of `reps` runs each way, per network size; both ways must give the
/// same bits.
fn wide(max: usize, rounds: usize) {
    use closed_loop::integrate::Bdf;
    use closed_loop::scenario::{example, CoverKind};
    println!(
        "the paper's example at theta = 15, 10 s: the loops compiled with AVX2 against the x86-64 baseline, alternating ({rounds} rounds; AVX2 on this processor: {})",
        closed_loop::wide::active()
    );
    println!(
        "{:>6} {:>8} {:>22} {:>22} {:>14}",
        "N", "states", "AVX2 best/median [ms]", "base best/median [ms]", "ratio (best)"
    );
    for &n in [47usize, 300, 1000].iter().filter(|&&n| n <= max) {
        let sc = example(n, 0.85, CoverKind::Paper, 1).expect("example builds");
        let cl = sc.assemble(15.0).expect("the example assembles");
        let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
        let s = closed_loop::simulate::SimulationSettings::default();
        let bdf = Bdf::default();
        let reps = if n <= 300 { 5 } else { 2 };
        let (mut on, mut off) = (Vec::new(), Vec::new());
        for _ in 0..rounds.max(1) {
            for (enabled, times) in [(true, &mut on), (false, &mut off)] {
                closed_loop::wide::set_enabled(enabled);
                let (t, r) = simulate_best(&cl, &z0, &s, &bdf, reps);
                times.push((t, r.i_x.to_bits(), r.stats.steps));
            }
        }
        closed_loop::wide::set_enabled(true);
        assert!(
            on.iter()
                .chain(&off)
                .all(|&(_, i, k)| (i, k) == (on[0].1, on[0].2)),
            "the two builds of the loops disagree"
        );
        let stats = |v: &[(f64, u64, usize)]| {
            let mut t: Vec<f64> = v.iter().map(|x| x.0 * 1e3).collect();
            t.sort_by(f64::total_cmp);
            (t[0], t[t.len() / 2])
        };
        let ((a, am), (b, bm)) = (stats(&on), stats(&off));
        println!(
            "{n:>6} {:>8} {:>22} {:>22} {:>13.2}x",
            cl.dim(),
            format!("{a:.1} / {am:.1}"),
            format!("{b:.1} / {bm:.1}"),
            b / a
        );
    }
}

/// Whether `simulate` (and its children) integrate by the exponential
/// spans (the default, as `cbdo simulate`'s) or by the BDF alone
/// (`--method bdf`).
static EXP: AtomicBool = AtomicBool::new(true);

fn child(args: &[String]) -> Option<serde_json::Value> {
    let exe = std::env::current_exe().ok()?;
    let mut cmd = Command::new(exe);
    cmd.args(args);
    let method = if EXP.load(Ordering::Relaxed) {
        "exp"
    } else {
        "bdf"
    };
    cmd.args(["--method", method]);
    let out = cmd.output().ok()?;
    if !out.status.success() {
        eprintln!(
            "case {args:?} failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        return None;
    }
    serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).ok()
}

fn scipy(design: &str) -> Option<serde_json::Value> {
    scipy_at(design, 1e-8, 0)
}

/// Whether scipy runs on the heap setting cbdo chose for itself
/// (`--scipy-huge-pages`) rather than in the user's environment.
static SCIPY_HUGE_PAGES: AtomicBool = AtomicBool::new(false);

/// `python3` in the environment the harness was started in: without the
/// huge-page setting that `prefer_huge_pages` gave this program (a user
/// runs scipy without it), unless `--scipy-huge-pages` asks to give scipy
/// the same setting as cbdo.
fn python() -> Command {
    let mut c = Command::new("python3");
    if closed_loop::memory::restarted_for_huge_pages() && !SCIPY_HUGE_PAGES.load(Ordering::Relaxed)
    {
        c.env_remove("GLIBC_TUNABLES")
            .env_remove("CBDO_RESTARTED_FOR_HUGE_PAGES");
    }
    c
}

/// How scipy's heap is set up, for the tables' headers.
fn scipy_heap() -> &'static str {
    let tunables = std::env::var("GLIBC_TUNABLES").unwrap_or_default();
    if !closed_loop::memory::restarted_for_huge_pages() {
        if tunables.contains("hugetlb=1") {
            "scipy and cbdo on huge pages (GLIBC_TUNABLES set by the user)"
        } else {
            "scipy and cbdo in the user's environment"
        }
    } else if SCIPY_HUGE_PAGES.load(Ordering::Relaxed) {
        "scipy on huge pages like cbdo (--scipy-huge-pages)"
    } else {
        "cbdo on huge pages (its default), scipy in the user's environment (--scipy-huge-pages gives it the same)"
    }
}

/// scipy's Radau on a design file at `rtol` (atol = rtol / 100), with
/// `samples` plant states in the answer (none if 0).
fn scipy_at(design: &str, rtol: f64, samples: usize) -> Option<serde_json::Value> {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/python/scipy_closed_loop.py");
    let out = python()
        .arg(script)
        .arg(design)
        .args([
            "--rtol",
            &rtol.to_string(),
            "--atol",
            &(rtol * 1e-2).to_string(),
        ])
        .args(["--samples", &samples.to_string()])
        .output()
        .ok()?;
    if !out.status.success() {
        eprintln!("scipy run failed: {}", String::from_utf8_lossy(&out.stderr));
        return None;
    }
    serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).ok()
}

fn simulate(max: usize, with_scipy: bool) {
    let method = if EXP.load(Ordering::Relaxed) {
        "exponential spans (the default; --method bdf for the BDF alone)"
    } else {
        "BDF (--method bdf)"
    };
    println!("the paper's example at theta = 15, 10 s, {method} rtol 1e-8 atol 1e-10 (best of several runs; each case in its own process)");
    println!(
        "{:>6} {:>8} {:>9} {:>12} {:>14} {:>10} {:>10}",
        "N", "states", "nnz(M)", "sim [ms]", "ms / sim. s", "peak MiB", "steps"
    );
    let dir = std::env::temp_dir().join(format!("cbdo-scaling-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let mut pts = Vec::new();
    let mut rows = Vec::new();
    for &n in [47usize, 100, 300, 1000, 3000, 10_000, 30_000, 100_000]
        .iter()
        .filter(|&&n| n <= max)
    {
        let reps = if n <= 300 {
            5
        } else if n <= 1000 {
            3
        } else {
            1
        };
        let design = dir.join(format!("design{n}.json"));
        let d = design.display().to_string();
        let want_design = with_scipy && matches!(n, 47 | 300 | 1000);
        let mut args = vec![
            "simulate-one".to_string(),
            n.to_string(),
            "paper".into(),
            reps.to_string(),
        ];
        if want_design {
            args.push(d.clone());
        }
        let Some(v) = child(&args) else { continue };
        let t = v["simulate_s"].as_f64().unwrap_or(f64::NAN);
        let states = v["states"].as_u64().unwrap_or(0);
        println!(
            "{:>6} {:>8} {:>9} {:>12.1} {:>14.2} {:>10.1} {:>10}",
            n,
            states,
            v["nnz"],
            t * 1e3,
            t * 1e3 / 10.0,
            v["peak_mib"].as_f64().unwrap_or(f64::NAN),
            v["steps"]
        );
        pts.push((states as f64, t));
        rows.push((n, v, if want_design { Some(d) } else { None }));
    }
    if pts.len() >= 3 {
        println!(
            "growth of the simulation time with the total observer dimension: exponent {:.2}",
            fit_exponent(&pts[1..])
        );
    }
    println!();
    println!("traditional observer (one set of all nodes) against the cover, same networks:");
    println!(
        "{:>6} {:>10} {:>10} {:>12} {:>12} {:>11} {:>11}",
        "N", "states", "cover st.", "time [ms]", "cover [ms]", "time ratio", "mem ratio"
    );
    for (n, v, _) in rows.iter().filter(|r| r.0 <= 100) {
        let Some(f) = child(&[
            "simulate-one".into(),
            n.to_string(),
            "full".into(),
            "1".into(),
        ]) else {
            continue;
        };
        let (tf, tc) = (
            f["simulate_s"].as_f64().unwrap_or(f64::NAN),
            v["simulate_s"].as_f64().unwrap_or(f64::NAN),
        );
        let (mf, mc) = (
            f["peak_mib"].as_f64().unwrap_or(f64::NAN),
            v["peak_mib"].as_f64().unwrap_or(f64::NAN),
        );
        println!(
            "{:>6} {:>10} {:>10} {:>12.1} {:>12.1} {:>10.1}x {:>10.1}x",
            n,
            f["states"],
            v["states"],
            tf * 1e3,
            tc * 1e3,
            tf / tc,
            mf / mc
        );
    }
    if with_scipy {
        println!();
        println!("scipy solve_ivp(Radau, exact sparse Jacobian, rtol 1e-8, atol 1e-10) on the same design files:");
        println!("({})", scipy_heap());
        println!(
            "{:>6} {:>8} {:>12} {:>12} {:>8} {:>16}",
            "N", "states", "scipy [ms]", "cbdo [ms]", "ratio", "rel. diff I_xr"
        );
        for (n, v, d) in &rows {
            let Some(d) = d else { continue };
            let Some(p) = scipy(d) else { continue };
            let (ts, tc) = (
                p["simulate_s"].as_f64().unwrap_or(f64::NAN),
                v["simulate_s"].as_f64().unwrap_or(f64::NAN),
            );
            let (is, ic) = (
                p["I_xr"].as_f64().unwrap_or(f64::NAN),
                v["I_xr"].as_f64().unwrap_or(f64::NAN),
            );
            println!(
                "{:>6} {:>8} {:>12.1} {:>12.1} {:>7.1}x {:>16.2e}",
                n,
                v["states"],
                ts * 1e3,
                tc * 1e3,
                ts / tc,
                (is - ic).abs() / is
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Child of `precision`: the example of `nodes` nodes at theta = 15 by
/// cbdo's default integrator (the exponential spans; the BDF alone with
/// `--method bdf` or where `bdf` says so, as for the reference) at `rtol`
/// (atol = rtol / 100), best of `reps`: time, steps, I_xr and the plant
/// state at `samples` equally spaced times.
fn simulate_tol(nodes: usize, rtol: f64, samples: usize, reps: usize, bdf_only: bool) {
    use closed_loop::expo::PiecewiseExp;
    use closed_loop::integrate::{Bdf, Integrator};
    use closed_loop::scenario::{example, CoverKind};
    use closed_loop::simulate::SimulationSettings;
    let sc = example(nodes, 0.85, CoverKind::Paper, 1).expect("example builds");
    let cl = sc.assemble(15.0).expect("the example assembles");
    let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
    let s = SimulationSettings {
        samples,
        ..Default::default()
    };
    let bdf = Bdf {
        rtol,
        atol: rtol * 1e-2,
        ..Default::default()
    };
    let exp = PiecewiseExp {
        bdf: bdf.clone(),
        ..Default::default()
    };
    let integ: &dyn Integrator = if bdf_only || !EXP.load(Ordering::Relaxed) {
        &bdf
    } else {
        &exp
    };
    let (t, r) = simulate_best(&cl, &z0, &s, integ, reps);
    println!(
        "{}",
        serde_json::json!({
            "simulate_s": t,
            "steps": r.stats.steps,
            "I_xr": r.i_x,
            "samples": r.plant,
        })
    );
}

/// Errors of a run against the reference: (max over samples and
/// components of |x - x_ref| / max |x_ref|, |I - I_ref| / I_ref).
fn errors(run: &serde_json::Value, reference: &serde_json::Value) -> (f64, f64) {
    let rows = |v: &serde_json::Value| -> Vec<Vec<f64>> {
        v["samples"]
            .as_array()
            .map(|a| {
                a.iter()
                    .map(|r| {
                        r.as_array()
                            .map(|x| x.iter().filter_map(|y| y.as_f64()).collect())
                            .unwrap_or_default()
                    })
                    .collect()
            })
            .unwrap_or_default()
    };
    let (x, xr) = (rows(run), rows(reference));
    let scale = xr
        .iter()
        .flatten()
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(f64::MIN_POSITIVE);
    let mut ex = if x.len() == xr.len() && !x.is_empty() {
        0.0f64
    } else {
        f64::NAN
    };
    for (a, b) in x.iter().zip(&xr) {
        if a.len() != b.len() {
            ex = f64::NAN;
            break;
        }
        for (p, q) in a.iter().zip(b) {
            ex = ex.max((p - q).abs() / scale);
        }
    }
    let (i, ir) = (
        run["I_xr"].as_f64().unwrap_or(f64::NAN),
        reference["I_xr"].as_f64().unwrap_or(f64::NAN),
    );
    (ex, (i - ir).abs() / ir)
}

/// cbdo's time at error `e`, interpolated log-log between the two runs
/// whose errors bracket it (`None` outside their range).
fn time_at_error(points: &[(f64, f64)], e: f64) -> Option<f64> {
    let mut p: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|(x, t)| x.is_finite() && *x > 0.0 && t.is_finite())
        .collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0));
    p.windows(2).find_map(|w| {
        let ((e0, t0), (e1, t1)) = (w[0], w[1]);
        (e0 <= e && e <= e1 && e1 > e0).then(|| {
            let s = (e.ln() - e0.ln()) / (e1.ln() - e0.ln());
            (t0.ln() + s * (t1.ln() - t0.ln())).exp()
        })
    })
}

/// Appends a run's time to its slot (keeping the run); `false` if it
/// failed.
fn record(
    slot: &mut Option<(serde_json::Value, Vec<f64>)>,
    run: Option<serde_json::Value>,
) -> bool {
    let Some(v) = run else { return false };
    let t = v["simulate_s"].as_f64().unwrap_or(f64::NAN);
    match slot {
        Some((_, ts)) => ts.push(t),
        None => *slot = Some((v, vec![t])),
    }
    true
}

/// The middle value (the upper one of an even count).
fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s.get(s.len() / 2).copied().unwrap_or(f64::NAN)
}

/// `median [min, max]` of ratios, or `n/a` if there are none.
fn ratio_range(r: &[f64]) -> String {
    if r.is_empty() {
        return "        n/a         ".to_string();
    }
    let (lo, hi) = r
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
    format!("{:5.1}x [{:4.1}, {:4.1}]", median(r), lo, hi)
}

fn precision(max: usize) {
    const SAMPLES: usize = 1001;
    let method = if EXP.load(Ordering::Relaxed) {
        "the exponential spans (the default; --method bdf for the BDF alone)"
    } else {
        "the BDF (--method bdf)"
    };
    println!("work against accuracy: the example at theta = 15, 10 s; cbdo by {method}; errors against cbdo's BDF at rtol 1e-12 (atol = rtol / 100 throughout)");
    println!("({})", scipy_heap());
    println!("e_x = max over {SAMPLES} samples and all plant states of |x - x_ref| / max |x_ref|; e_I = |I_xr - I_ref| / I_ref");
    let dir = std::env::temp_dir().join(format!("cbdo-precision-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    for &n in [47usize, 1000].iter().filter(|&&n| n <= max) {
        let design = dir.join(format!("design{n}.json"));
        let d = design.display().to_string();
        if child(&[
            "simulate-one".into(),
            n.to_string(),
            "paper".into(),
            "1".into(),
            d.clone(),
        ])
        .is_none()
        {
            continue;
        }
        let run_with = |rtol: f64, reps: usize, integ: &str| {
            child(&[
                "simulate-tol".into(),
                n.to_string(),
                rtol.to_string(),
                SAMPLES.to_string(),
                reps.to_string(),
                integ.into(),
            ])
        };
        let run = |rtol: f64, reps: usize| run_with(rtol, reps, "default");
        let Some(reference) = run_with(1e-12, 1, "bdf") else {
            continue;
        };
        println!();
        println!("N = {n}:");
        // rounds of every cbdo tolerance then every scipy tolerance: the
        // ratios are taken within a round, between runs minutes apart at
        // most, so that the machine's drift (it slows under sustained
        // load, and its speed moves by tens of per cent from one minute to
        // the next) enters each ratio once; the median and the range of
        // the rounds' ratios are reported
        let (reps, rounds) = if n <= 100 { (3, 5) } else { (1, 3) };
        let cbdo_tols = [1e-6, 1e-7, 1e-8, 1e-9, 1e-10];
        let scipy_tols = [1e-7, 1e-8, 1e-9];
        // per tolerance: the run (errors and steps are the same every
        // round) and its time in each round
        let mut ours: Vec<Option<(serde_json::Value, Vec<f64>)>> = vec![None; cbdo_tols.len()];
        let mut theirs: Vec<Option<(serde_json::Value, Vec<f64>)>> = vec![None; scipy_tols.len()];
        let mut complete = 0;
        for _ in 0..rounds {
            let mut ok = true;
            for (slot, &rtol) in ours.iter_mut().zip(&cbdo_tols) {
                ok &= record(slot, run(rtol, reps));
            }
            for (slot, &rtol) in theirs.iter_mut().zip(&scipy_tols) {
                ok &= record(slot, scipy_at(&d, rtol, SAMPLES));
            }
            if !ok {
                break;
            }
            complete += 1;
        }
        if complete == 0 {
            println!("  (no complete round: a run failed)");
            continue;
        }
        println!(
            "{:>8} {:>8} {:>12} {:>7} {:>10} {:>10}   time in each of {complete} rounds [ms]",
            "tool", "rtol", "median [ms]", "steps", "e_x", "e_I"
        );
        // each run's errors (the same every round), computed once
        let errs = |slots: &[Option<(serde_json::Value, Vec<f64>)>]| -> Vec<(f64, f64)> {
            slots
                .iter()
                .map(|s| {
                    s.as_ref()
                        .map_or((f64::NAN, f64::NAN), |(v, _)| errors(v, &reference))
                })
                .collect()
        };
        let (our_err, their_err) = (errs(&ours), errs(&theirs));
        let print_row = |tool: &str,
                         rtol: f64,
                         slot: &Option<(serde_json::Value, Vec<f64>)>,
                         (ex, ei): (f64, f64)| {
            let Some((v, ts)) = slot else { return };
            println!(
                "{:>8} {:>8.0e} {:>12.1} {:>7} {:>10.2e} {:>10.2e}   {}",
                tool,
                rtol,
                median(ts) * 1e3,
                v["steps"],
                ex,
                ei,
                ts.iter()
                    .map(|x| format!("{:.1}", x * 1e3))
                    .collect::<Vec<_>>()
                    .join(" ")
            );
        };
        for ((slot, &rtol), &e) in ours.iter().zip(&cbdo_tols).zip(&our_err) {
            print_row("cbdo", rtol, slot, e);
        }
        for ((slot, &rtol), &e) in theirs.iter().zip(&scipy_tols).zip(&their_err) {
            print_row("scipy", rtol, slot, e);
        }
        // cbdo's (error, time) points of round `r`
        let points = |r: usize, on_i: bool| -> Vec<(f64, f64)> {
            ours.iter()
                .zip(&our_err)
                .filter_map(|(s, &(ex, ei))| {
                    s.as_ref()
                        .map(|(_, ts)| (if on_i { ei } else { ex }, ts[r]))
                })
                .collect()
        };
        println!("  cbdo faster than scipy by (median of the rounds' ratios [min, max]):");
        for ((slot, &rtol), &(ex, ei)) in theirs.iter().zip(&scipy_tols).zip(&their_err) {
            let Some((_, ts)) = slot else { continue };
            let same_tol = cbdo_tols
                .iter()
                .position(|&o| (o / rtol - 1.0).abs() < 1e-9)
                .and_then(|k| ours[k].as_ref());
            let ratios = |f: &dyn Fn(usize) -> Option<f64>| -> Vec<f64> {
                (0..complete)
                    .filter_map(|r| f(r).map(|t| ts[r] / t))
                    .collect()
            };
            let by_tol = ratios(&|r| same_tol.map(|(_, ours)| ours[r]));
            let by_x = ratios(&|r| time_at_error(&points(r, false), ex));
            let by_i = ratios(&|r| time_at_error(&points(r, true), ei));
            println!(
                "    scipy at rtol {rtol:.0e}: {} at the same rtol, {} at the same e_x, {} at the same e_I",
                ratio_range(&by_tol),
                ratio_range(&by_x),
                ratio_range(&by_i),
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The harness's dense test matrices (closed form, the same in
/// `python/scipy_dense.py`): `M_ij = sin(0.7 i + 1.3 j + 0.1 i j) / sqrt(n)`,
/// `B_ik = sin(0.3 i + 2.1 k + 0.17 i k)` with `n / 10` columns.
fn dense_matrices(n: usize) -> (faer::Mat<f64>, faer::Mat<f64>) {
    let m = faer::Mat::from_fn(n, n, |i, j| {
        let (i, j) = (i as f64, j as f64);
        (0.7 * i + 1.3 * j + 0.1 * i * j).sin() / (n as f64).sqrt()
    });
    let b = faer::Mat::from_fn(n, (n / 10).max(1), |i, k| {
        let (i, k) = (i as f64, k as f64);
        (0.3 * i + 2.1 * k + 0.17 * i * k).sin()
    });
    (m, b)
}

/// The four dense toolbox solvers of one harness row, with their residual
/// relative to the data (the toolbox's definitions).
fn dense_problem(n: usize, what: &str) -> Box<dyn Fn() -> f64> {
    use observer_design::{care, dare, dlyap, eigenvalues, lyap};
    let (m, b) = dense_matrices(n);
    let q = faer::Mat::<f64>::identity(n, n);
    let r = faer::Mat::<f64>::identity(b.ncols(), b.ncols());
    match what {
        "lyap" => {
            let mut a = m;
            for i in 0..n {
                a[(i, i)] -= 3.0;
            }
            Box::new(move || {
                let x = lyap(a.as_ref(), q.as_ref()).expect("solves");
                (&a * &x + &x * a.transpose() + &q).norm_l2()
                    / (2.0 * a.norm_l2() * x.norm_l2() + q.norm_l2())
            })
        }
        "dlyap" => {
            let rho = eigenvalues(m.as_ref())
                .iter()
                .map(|z| z.0.hypot(z.1))
                .fold(0.0, f64::max);
            let a = &m * (0.9 / rho);
            Box::new(move || {
                let x = dlyap(a.as_ref(), q.as_ref()).expect("solves");
                let an = a.norm_l2();
                (&a * &x * a.transpose() - &x + &q).norm_l2()
                    / (an * an * x.norm_l2() + x.norm_l2() + q.norm_l2())
            })
        }
        "care" => Box::new(move || {
            care(m.as_ref(), b.as_ref(), q.as_ref(), r.as_ref())
                .expect("solves")
                .residual
        }),
        _ => Box::new(move || {
            dare(m.as_ref(), b.as_ref(), q.as_ref(), r.as_ref())
                .expect("solves")
                .residual
        }),
    }
}

/// The toolbox's dense solvers beside scipy's (`python/scipy_dense.py`):
/// best of three up to n = 500, one run above, on each side; then the
/// exponent `p` of `t ~ n^p` fitted over the sizes run.
fn dense(max: usize, with_scipy: bool) {
    println!("dense toolbox solvers against scipy (M_ij = sin(0.7i + 1.3j + 0.1ij)/sqrt(n), B with n/10 columns, Q = I, R = I)");
    println!("  lyap: A = M - 3I; dlyap: A = 0.9 M / rho(M); care, dare: A = M");
    println!(
        "{:>6} {:>8} {:>10} {:>10} {:>10} {:>10} {:>8}",
        "n", "problem", "cbdo [s]", "residual", "scipy [s]", "residual", "ratio"
    );
    let sizes: Vec<usize> = [200usize, 500, 1000]
        .into_iter()
        .filter(|&n| n <= max)
        .collect();
    // per problem: (n, toolbox seconds, scipy seconds)
    type Row = Vec<(f64, f64, f64)>;
    let mut times: Vec<(&str, Row)> = Vec::new();
    for what in ["lyap", "dlyap", "care", "dare"] {
        let mut row = Vec::new();
        for &n in &sizes {
            let solve = dense_problem(n, what);
            let reps = if n <= 500 { 3 } else { 1 };
            let mut res = f64::NAN;
            let t = time_best(reps, || res = solve());
            let py = if with_scipy {
                scipy_dense(n, what)
            } else {
                None
            };
            let ts = print_dense(n, what, t, res, py);
            row.push((n as f64, t, ts));
        }
        times.push((what, row));
    }
    if sizes.len() >= 2 {
        println!("exponent p of t ~ n^p (least squares over n = {sizes:?}):");
        for (what, row) in &times {
            let ours: Vec<(f64, f64)> = row.iter().map(|r| (r.0, r.1)).collect();
            let theirs: Vec<(f64, f64)> = row.iter().map(|r| (r.0, r.2)).collect();
            let e = exponent(&theirs);
            let scipy = if e.is_finite() {
                format!(", scipy {e:.2}")
            } else {
                String::new()
            };
            println!("{what:>8}: cbdo {:.2}{scipy}", exponent(&ours));
        }
    }
}

/// Least-squares slope of `log t` against `log n`.
fn exponent(points: &[(f64, f64)]) -> f64 {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| p.1.is_finite() && p.1 > 0.0)
        .map(|p| (p.0.ln(), p.1.ln()))
        .collect();
    let k = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / k,
        pts.iter().map(|p| p.1).sum::<f64>() / k,
    );
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    sxy / sxx
}

fn print_dense(n: usize, what: &str, t: f64, res: f64, py: Option<serde_json::Value>) -> f64 {
    match py {
        Some(p) => {
            let ts = p["seconds"].as_f64().unwrap_or(f64::NAN);
            println!(
                "{n:>6} {what:>8} {t:>10.3} {res:>10.2e} {ts:>10.3} {:>10.2e} {:>7.1}x",
                p["residual"].as_f64().unwrap_or(f64::NAN),
                ts / t
            );
            ts
        }
        None => {
            println!("{n:>6} {what:>8} {t:>10.3} {res:>10.2e}");
            f64::NAN
        }
    }
}

fn scipy_dense(n: usize, what: &str) -> Option<serde_json::Value> {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/python/scipy_dense.py");
    let out = python()
        .arg(script)
        .arg(n.to_string())
        .arg(what)
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).ok()
}

/// Per-node design and controller gains at scale.
fn design(max: usize) {
    use closed_loop::scenario::{example, CoverKind};
    use observer_design::{
        dense_gain, design_nodes, localized_lqr, truncated_lqr, HighGainSettings,
    };
    println!(
        "per-node high-gain design and localized LQR (n = 2, k = 2 hops), the paper's example"
    );
    println!(
        "{:>7} {:>16} {:>20}",
        "N", "design [ms]", "localized LQR [ms]"
    );
    for &n in [1000usize, 10_000].iter().filter(|&&n| n <= max) {
        let sc = example(n, 0.85, CoverKind::Paper, 1).expect("example");
        let s = HighGainSettings {
            theta: 15.0,
            ..Default::default()
        };
        let td = time_best(3, || {
            std::hint::black_box(design_nodes(&sc.sys, &s).expect("design"));
        });
        let tl = time_best(1, || {
            std::hint::black_box(localized_lqr(&sc.sys, 2, 1.0, 1.0).expect("lqr"));
        });
        println!("{n:>7} {:>16.1} {:>20.1}", td * 1e3, tl * 1e3);
    }
    println!();
    println!(
        "localized LQR against the exact (truncated) centralized LQR, on the example with its"
    );
    println!(
        "coupling c_i V_i V_j scaled up 10^8 times (the example's own coupling, ~1e-8, makes every"
    );
    println!("LQR gain decoupled and the comparison trivial):");
    println!(
        "{:>6} {:>6} {:>18} {:>16} {:>22}",
        "N", "hops", "rel. gain error", "exact LQR [ms]", "truncation cost [%]"
    );
    for &n in &[50usize, 200] {
        let pe = cover_graph::random_grid(n, 3.0, 1);
        let phys = cover_graph::PhysicalNetwork::from_edges(n, &pe, false).expect("network");
        let mut par = observer_design::MicrogridParameters::random(n, 1);
        par.k_p.iter_mut().for_each(|k| *k *= 1e8);
        let sys = observer_design::microgrid_system(&phys, &par).expect("system");
        let t0 = Instant::now();
        let (kt, rep) = truncated_lqr(&sys, 1.0, 1.0).expect("exact lqr");
        let te = t0.elapsed().as_secs_f64();
        let dt = dense_gain(&sys, &kt);
        for hops in [1usize, 2, 3] {
            let kl = localized_lqr(&sys, hops, 1.0, 1.0).expect("lqr");
            let dl = dense_gain(&sys, &kl);
            println!(
                "{n:>6} {hops:>6} {:>18.2e} {:>16.1} {:>18.3e}",
                (&dt - &dl).norm_l2() / dt.norm_l2(),
                te * 1e3,
                rep.cost_increase_pct
            );
        }
    }
    #[cfg(feature = "lmi")]
    {
        use observer_design::lmi::structured_feedback;
        println!();
        println!("structured-feedback LMI (block-diagonal X, Y with the sparsity of N_i + {{i}}), clarabel:");
        println!(
            "{:>6} {:>10} {:>12} {:>10} {:>12}",
            "N", "variables", "LMI rows", "iters", "time [s]"
        );
        for &n in &[5usize, 10, 20, 40, 60, 70, 80] {
            let sc = example(n, 0.85, CoverKind::Paper, 1).expect("example");
            match structured_feedback(&sc.sys) {
                Ok((_, info)) => println!(
                    "{n:>6} {:>10} {:>12} {:>10} {:>12.3}",
                    info.variables, info.constraint_rows, info.iterations, info.seconds
                ),
                Err(e) => println!("{n:>6} failed: {e}"),
            }
        }
    }
}

/// Mean observer dimension against the similarity `S_pc`, for every
/// strategy and the bounds, on random networks; optionally an SVG plot.
fn quality(nodes: usize, svg: Option<&str>) {
    use closed_loop::plot::{lines, Curve};
    use cover_solver::{
        lower_bounds, prune, CoverCost, CoverProblem, CoverStrategy, PairMerge, PaperGreedy,
        PaperGreedySettings,
    };
    let sims = [0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 1.0];
    let seeds = 10u64;
    let names = [
        "paper phase 1",
        "paper (with merging)",
        "paper + prune",
        "pair-merge",
        "lower bound |N_i + {i}|",
        "lower bound, improved",
    ];
    let mut curves: Vec<Curve> = names
        .iter()
        .enumerate()
        .map(|(k, n)| Curve {
            label: n.to_string(),
            points: vec![],
            dashed: k >= 4,
        })
        .collect();
    println!("mean observer dimension n D(P_i) (n = 2), N = {nodes}, mean degree 3, {seeds} seeds");
    print!("{:>6}", "S_pc");
    for n in &names {
        print!(" {:>24}", n);
    }
    println!();
    for &s in &sims {
        let mut acc = [0.0f64; 6];
        for seed in 0..seeds {
            let pl = cover_graph::random_grid(nodes, 3.0, 700 + seed);
            let cl = cover_graph::rewire_communication(nodes, &pl, s, 800 + seed);
            let p = cover_graph::PhysicalNetwork::from_edges(nodes, &pl, false).expect("net");
            let c = cover_graph::CommNetwork::from_edges(nodes, &cl).expect("net");
            let problem = CoverProblem::new(&p, &c).expect("problem");
            let mean = |cover: &cover_solver::Cover| {
                CoverCost::of(cover, &c, 2).total as f64 / nodes as f64
            };
            let p1 = PaperGreedy::new(PaperGreedySettings {
                phase1_only: true,
                ..Default::default()
            })
            .solve(&problem)
            .expect("cover")
            .cover;
            let pg = PaperGreedy::default().solve(&problem).expect("cover").cover;
            let mut pp = pg.clone();
            prune(&problem, &mut pp);
            let pm = PairMerge::default().solve(&problem).expect("cover").cover;
            let lb = lower_bounds(&problem);
            let vals = [
                mean(&p1),
                mean(&pg),
                mean(&pp),
                mean(&pm),
                2.0 * lb.basic_sum as f64 / nodes as f64,
                2.0 * lb.improved_sum as f64 / nodes as f64,
            ];
            for (a, v) in acc.iter_mut().zip(vals) {
                *a += v / seeds as f64;
            }
        }
        print!("{s:>6.2}");
        for (k, a) in acc.iter().enumerate() {
            print!(" {:>24.2}", a);
            curves[k].points.push((s, *a));
        }
        println!();
    }
    if let Some(path) = svg {
        lines(
            std::path::Path::new(path),
            &curves,
            &format!("Cover quality against network similarity (N = {nodes}, {seeds} random networks each)"),
            "similarity S_pc of the physical and communication networks",
            "mean observer dimension  [states per agent, n = 2]",
        )
        .expect("plot");
        println!("wrote {path}");
    }
}

fn main() {
    // as `cbdo` does (its children inherit the setting)
    closed_loop::memory::prefer_huge_pages();
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "--scipy-huge-pages") {
        SCIPY_HUGE_PAGES.store(true, Ordering::Relaxed);
    }
    let flag = |name: &str| args.iter().position(|a| a == name);
    match flag("--method")
        .and_then(|k| args.get(k + 1))
        .map(String::as_str)
    {
        None | Some("exp") => {}
        Some("bdf") => EXP.store(false, Ordering::Relaxed),
        Some(other) => {
            eprintln!("error: unknown --method '{other}' (known: bdf, exp)");
            std::process::exit(2);
        }
    }
    let max = flag("--max")
        .and_then(|k| args.get(k + 1))
        .and_then(|v| v.parse().ok());
    match args.first().map(String::as_str) {
        Some("cover") | None => cover(max.unwrap_or(100_000)),
        Some("cover-python") => cover_python(&args),
        Some("simulate") => simulate(max.unwrap_or(10_000), flag("--scipy").is_some()),
        Some("dense") => dense(max.unwrap_or(1000), flag("--scipy").is_some()),
        Some("design") => design(max.unwrap_or(10_000)),
        Some("quality") => quality(
            max.unwrap_or(200),
            args.iter()
                .position(|a| a == "--svg")
                .and_then(|k| args.get(k + 1))
                .map(String::as_str),
        ),
        Some("precision") => precision(max.unwrap_or(1000)),
        Some("runtime") => runtime(max.unwrap_or(1000)),
        Some("threads") => threads(max.unwrap_or(10_000)),
        Some("expo") => expo(max.unwrap_or(300)),
        Some("expo-sweep") => expo_sweep(max.unwrap_or(300)),
        Some("wide") => wide(
            max.unwrap_or(1000),
            flag("--rounds")
                .and_then(|k| args.get(k + 1))
                .and_then(|v| v.parse().ok())
                .unwrap_or(5),
        ),
        Some("simulate-tol") => {
            let n = args.get(1).and_then(|v| v.parse().ok()).unwrap_or(47);
            let rtol = args.get(2).and_then(|v| v.parse().ok()).unwrap_or(1e-8);
            let samples = args.get(3).and_then(|v| v.parse().ok()).unwrap_or(201);
            let reps = args.get(4).and_then(|v| v.parse().ok()).unwrap_or(1);
            simulate_tol(
                n,
                rtol,
                samples,
                reps,
                args.get(5).is_some_and(|v| v == "bdf"),
            );
        }
        Some("simulate-one") => {
            let n = args.get(1).and_then(|v| v.parse().ok()).unwrap_or(47);
            let full = args.get(2).is_some_and(|v| v == "full");
            let reps = args.get(3).and_then(|v| v.parse().ok()).unwrap_or(1);
            let design = args.get(4).filter(|a| !a.starts_with("--"));
            simulate_one(n, full, reps, design.map(String::as_str));
        }
        Some(other) => {
            eprintln!(
                "error: unknown harness '{other}' (known: cover, cover-python, simulate, simulate-one, simulate-tol, precision, expo, expo-sweep, dense, design, quality, runtime, threads, wide)"
            );
            std::process::exit(2);
        }
    }
}

/// One in-process run of the agent runtime: (seconds, output).
fn runtime_case(design: &closed_loop::design_file::Design) -> (f64, agent_runtime::RunOutput) {
    let settings = agent_runtime::RunSettings {
        period: 1e-3,
        samples: 11,
        ..agent_runtime::RunSettings::default()
    };
    let t0 = Instant::now();
    let out = agent_runtime::run(
        design,
        &settings,
        &mut agent_runtime::InProcess,
        &mut |_| {},
    )
    .expect("the runtime runs");
    (t0.elapsed().as_secs_f64(), out)
}

/// Bytes per agent per second (max, mean) of a run.
fn bandwidth(out: &agent_runtime::RunOutput) -> (f64, f64) {
    let per: Vec<f64> = out
        .traffic
        .bytes
        .iter()
        .map(|b| b.1 as f64 / out.t_stop)
        .collect();
    (
        per.iter().copied().fold(0.0, f64::max),
        per.iter().sum::<f64>() / per.len() as f64,
    )
}

fn runtime(max: usize) {
    use closed_loop::scenario::{example, CoverKind};
    println!("agent runtime, theta = 15, h = 1 ms, 10 s (10,000 samples), in-process");
    println!(
        "{:>6} {:>10} {:>11} {:>10} {:>14} {:>22} {:>26}",
        "agents",
        "time [s]",
        "samples/s",
        "x real",
        "peak [MiB]",
        "mem/agent max/mean kB",
        "bytes/agent/s max/mean MB"
    );
    let dir = std::env::temp_dir().join(format!("cbdo-runtime-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch folder");
    for nodes in [47usize, 300, 1000].into_iter().filter(|&n| n <= max) {
        let sc = example(nodes, 0.85, CoverKind::Paper, 1).expect("example builds");
        let (design, extra) = sc.design_file(15.0, None).expect("design");
        let (t, out) = runtime_case(&design);
        let (bmax, bmean) = bandwidth(&out);
        println!(
            "{nodes:>6} {t:>10.3} {:>11.0} {:>10.2} {:>14.1} {:>10.1} / {:>9.1} {:>12.3} / {:>11.3}",
            out.samples_done as f64 / t,
            10.0 / t,
            peak_mib(),
            out.memory_per_agent.0 as f64 / 1e3,
            out.memory_per_agent.1 / 1e3,
            bmax / 1e6,
            bmean / 1e6
        );
        // the traditional observer: every agent sends its n N estimates to
        // every communication neighbour at every sample
        let n = design.sys.n() as f64;
        let degs: Vec<f64> = (0..nodes)
            .map(|l| design.comm.neighbors(l).len() as f64)
            .collect();
        let trad = |d: f64| 8.0 * n * nodes as f64 * d / 1e-3;
        let tmax = degs.iter().copied().fold(0.0, f64::max);
        let tmean = degs.iter().sum::<f64>() / nodes as f64;
        if nodes == 47 {
            let full = example(nodes, 0.85, CoverKind::Full, 1).expect("example builds");
            let (fd, _) = full.design_file(15.0, None).expect("design");
            let (tf, fo) = runtime_case(&fd);
            let (fmax, fmean) = bandwidth(&fo);
            println!(
                "{:>6} traditional observer, run: {tf:.3} s, bytes/agent/s max {:.3} / mean {:.3} MB (counted: {:.3} / {:.3}); cover-based {:.1}x / {:.1}x less",
                "", fmax / 1e6, fmean / 1e6, trad(tmax) / 1e6, trad(tmean) / 1e6, fmax / bmax, fmean / bmean
            );
            let path = dir.join("d47.json");
            std::fs::write(&path, design.to_json(&extra).to_string()).expect("write design");
            zenoh_side_by_side(&path, t);
        } else {
            println!(
                "{:>6} traditional observer, counted: bytes/agent/s max {:.3} / mean {:.3} MB; cover-based {:.1}x / {:.1}x less",
                "", trad(tmax) / 1e6, trad(tmean) / 1e6, trad(tmax) / bmax, trad(tmean) / bmean
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The 47-node run over Zenoh (3 agent processes) with the built `cbdo`.
fn zenoh_side_by_side(design: &std::path::Path, in_process_s: f64) {
    let exe = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/release/cbdo");
    if !exe.exists() {
        println!(
            "{:>6} zenoh: build `cargo build --release` first to compare",
            ""
        );
        return;
    }
    let out = design.with_file_name("zenoh");
    let st = Command::new(&exe)
        .arg("run")
        .arg(design)
        .args([
            "--period",
            "1e-3",
            "--samples",
            "11",
            "--transport",
            "zenoh",
            "--processes",
            "3",
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("cbdo runs");
    if !st.status.success() {
        println!(
            "{:>6} zenoh failed: {}",
            "",
            String::from_utf8_lossy(&st.stderr)
        );
        return;
    }
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary"))
            .expect("json");
    let z = s["elapsed_s"].as_f64().unwrap_or(f64::NAN);
    println!(
        "{:>6} zenoh, 3 agent processes + plant, lock-step: {z:.3} s, {:.0} samples/s ({:.1}x the in-process time)",
        "",
        s["samples_per_second"].as_f64().unwrap_or(f64::NAN),
        z / in_process_s
    );
}

#[cfg(test)]
mod tests {
    use super::time_at_error;

    /// On a power law `t = e^-0.25` the log-log interpolation is exact
    /// inside the runs' range and refuses outside it.
    #[test]
    fn time_at_error_interpolates_log_log() {
        let law = |e: f64| e.powf(-0.25);
        let runs: Vec<(f64, f64)> = [1e-6, 1e-8, 1e-7, 1e-9]
            .iter()
            .map(|&e| (e, law(e)))
            .collect();
        for e in [3e-9, 2e-8, 5e-7] {
            let t = time_at_error(&runs, e).expect("inside");
            assert!((t / law(e) - 1.0).abs() < 1e-12, "{e}: {t}");
        }
        assert!(time_at_error(&runs, 1e-10).is_none());
        assert!(time_at_error(&runs, 1e-5).is_none());
    }
}
