//! `cbdo design`, `cbdo simulate` and `cbdo demo` as a user runs them.

use std::path::{Path, PathBuf};

mod common;

use common::{cbdo, grids};

fn tmp(name: &str) -> common::Scratch {
    common::tmp("sim", name)
}

fn design(dir: &Path, theta: &str) -> PathBuf {
    let out = dir.join("design.json");
    let st = cbdo()
        .args(["design", "--physical"])
        .arg(grids().join("case14.csv"))
        .arg("--comm")
        .arg(grids().join("case14.comm.csv"))
        .args(["--theta", theta, "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    out
}

/// `x0^T P x0` with `A_cl^T P + P A_cl + I = 0`, `A_cl = A + B K` dense
/// from a design file (MODEL.md §5, §8): the centralized `I_xc` over an
/// infinite horizon.
fn centralized_cost(design: &Path) -> f64 {
    use observer_design::faer::Mat;
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(design).unwrap()).unwrap();
    let (nodes, n) = (
        v["nodes"].as_u64().unwrap() as usize,
        v["n"].as_u64().unwrap() as usize,
    );
    let mat = |x: &serde_json::Value| -> Mat<f64> {
        let rows: Vec<Vec<f64>> = serde_json::from_value(x.clone()).unwrap();
        Mat::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
    };
    let mut acl = Mat::<f64>::zeros(nodes * n, nodes * n);
    for b in v["A"].as_array().unwrap() {
        let (i, j) = (
            b["i"].as_u64().unwrap() as usize,
            b["j"].as_u64().unwrap() as usize,
        );
        let blk = mat(&b["value"]);
        for r in 0..n {
            for c in 0..n {
                acl[(i * n + r, j * n + c)] += blk[(r, c)];
            }
        }
    }
    let bs: Vec<Mat<f64>> = v["B"].as_array().unwrap().iter().map(mat).collect();
    for k in v["K"].as_array().unwrap() {
        let (i, j) = (
            k["i"].as_u64().unwrap() as usize,
            k["j"].as_u64().unwrap() as usize,
        );
        let bk = &bs[i] * mat(&k["value"]);
        for r in 0..n {
            for c in 0..n {
                acl[(i * n + r, j * n + c)] += bk[(r, c)];
            }
        }
    }
    let x0: Vec<f64> = serde_json::from_value(v["x0"].clone()).unwrap();
    let x0 = Mat::from_fn(nodes * n, 1, |i, _| x0[i]);
    let q = Mat::<f64>::identity(nodes * n, nodes * n);
    let p = observer_design::lyap(acl.transpose(), q.as_ref()).unwrap();
    (x0.transpose() * &p * &x0)[(0, 0)]
}

#[test]
fn design_then_simulate_writes_the_model_outputs() {
    let d = tmp("ok");
    let f = design(&d, "9");
    let st = cbdo()
        .arg("simulate")
        .arg(&f)
        .arg("--out")
        .arg(d.join("run"))
        .args(["--samples", "11"])
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let csv = std::fs::read_to_string(d.join("run/trajectory.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert!(lines[0].starts_with("t,x0_0,x0_1,x1_0"), "{}", lines[0]);
    assert_eq!(lines.len(), 12, "header + 11 samples");
    assert!(lines[11].starts_with("10,"), "{}", lines[11]);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("run/summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["status"], "completed");
    assert!((s["t_stop"].as_f64().unwrap() - 10.0).abs() < 1e-12);
    // I_xc against the infinite-horizon cost x0^T P x0 of the centralized
    // linear loop, A_cl^T P + P A_cl + I = 0, from the design file alone
    // (the slowest pole is -1: the tail beyond t = 10 is below 1e-8)
    let i_xc = s["I_xc"].as_f64().unwrap();
    let reference = centralized_cost(&f);
    assert!(
        (i_xc - reference).abs() <= 1e-6 * reference,
        "I_xc {i_xc} against x0^T P x0 = {reference}"
    );
    // the distributed loop pays for its estimates, and converges
    assert!(s["I_xr"].as_f64().unwrap() > i_xc);
    assert!(s["observer_error_final"].as_f64().unwrap() < 1e-6);
    // the observer error over time: decaying, its last value the summary's
    let err = std::fs::read_to_string(d.join("run/observer_error.csv")).unwrap();
    let rows: Vec<(f64, f64)> = err
        .lines()
        .skip(1)
        .map(|l| {
            let (t, e) = l.split_once(',').unwrap();
            (t.parse().unwrap(), e.parse().unwrap())
        })
        .collect();
    assert!(err.starts_with("t,observer_error\n"));
    assert_eq!(rows.len(), 11);
    assert!(rows[10].1 < 1e-6 * rows[0].1, "{rows:?}");
    assert!((rows[10].1 - s["observer_error_final"].as_f64().unwrap()).abs() < 1e-12 * rows[0].1);
    for (plot, text) in [
        ("trajectory.svg", "distributed x_r"),
        ("observer_error.svg", "time t [s]"),
    ] {
        let svg = std::fs::read_to_string(d.join("run").join(plot)).unwrap();
        assert!(svg.contains(text), "{plot}: {text} missing");
    }
}

#[test]
fn a_diverging_design_stops_with_exit_code_3() {
    let d = tmp("div");
    let f = design(&d, "5");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&f).unwrap()).unwrap();
    // every node's own dynamics strongly unstable: the saturated control
    // cannot hold it, the plant blows up
    for b in v["A"].as_array_mut().unwrap() {
        if b["i"] == b["j"] {
            b["value"] = serde_json::json!([[3.0, 1.0], [0.0, 3.0]]);
        }
    }
    std::fs::write(&f, v.to_string()).unwrap();
    let st = cbdo()
        .arg("simulate")
        .arg(&f)
        .arg("--out")
        .arg(d.join("run"))
        .output()
        .unwrap();
    assert_eq!(
        st.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let e = String::from_utf8_lossy(&st.stderr);
    assert!(
        e.contains("diverged at t = ") && e.contains("state #"),
        "{e}"
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("run/summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["status"], "diverged");
    let t_stop = s["t_stop"].as_f64().unwrap();
    assert!(t_stop < 10.0);
    let csv = std::fs::read_to_string(d.join("run/trajectory.csv")).unwrap();
    let last_t: f64 = csv
        .lines()
        .last()
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((last_t - t_stop).abs() < 1e-9, "last row at t_stop");
}

#[test]
fn bad_design_file_is_exit_code_2_naming_the_key() {
    let d = tmp("bad");
    let f = design(&d, "5");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&f).unwrap()).unwrap();
    v["B"][3] = serde_json::json!([[0.0, 1.0]]);
    std::fs::write(&f, v.to_string()).unwrap();
    let st = cbdo().arg("simulate").arg(&f).output().unwrap();
    assert_eq!(st.status.code(), Some(2));
    let e = String::from_utf8_lossy(&st.stderr);
    assert!(
        e.contains("key \"B\"[3]: expected a 2x1 matrix, got 1 rows"),
        "{e}"
    );
    std::fs::write(&f, "{not json").unwrap();
    let st = cbdo().arg("simulate").arg(&f).output().unwrap();
    assert_eq!(st.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&st.stderr).contains("not valid JSON"));
}

#[test]
fn demo_runs_end_to_end_on_a_small_network() {
    let d = tmp("demo");
    let st = cbdo()
        .args(["demo", "--nodes", "10", "--initial-states", "2", "--out"])
        .arg(&d)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let out = String::from_utf8_lossy(&st.stdout);
    assert!(
        out.contains("after merging") && out.contains("traditional observer (theta = 15)"),
        "{out}"
    );
    for f in [
        "summary.json",
        "sweep.csv",
        "closed_loop.svg",
        "observer_error.svg",
        "observer_error_theta15.csv",
        "performance.svg",
        "dimensions.svg",
        "convergence.svg",
        "deviation.svg",
        "paper_trajectories.svg",
        "dimension_summary.svg",
        "report.html",
        "trajectory_theta15.csv",
    ] {
        let p = d.join(f);
        assert!(
            p.exists() && std::fs::metadata(&p).unwrap().len() > 100,
            "{f}"
        );
    }
    let svg = std::fs::read_to_string(d.join("performance.svg")).unwrap();
    assert!(svg.contains("observer gain theta") && svg.contains("I_xr - I_xc"));
    // the paper's layouts: x_c alone first, then theta = 15, 7, 2; the
    // max / mean / min bars with their values
    let svg = std::fs::read_to_string(d.join("paper_trajectories.svg")).unwrap();
    let at = |s: &str| svg.find(s).unwrap_or_else(|| panic!("{s}"));
    assert!(at("centralized law x_c") < at("theta = 15:"));
    assert!(at("theta = 15:") < at("theta = 7:") && at("theta = 7:") < at("theta = 2:"));
    let bars = std::fs::read_to_string(d.join("dimension_summary.svg")).unwrap();
    // (traditional: n N = 20 states on every agent)
    for label in [
        "traditional",
        "before merging",
        "after merging",
        "max",
        "mean",
        "min",
        "\n20\n",
    ] {
        assert!(bars.contains(label), "{label}");
    }
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
    let sweep = s["sweep"].as_array().unwrap();
    assert_eq!(sweep.len(), 7);
    // MODEL.md §7's claims on this run: no theta diverges, the gap to the
    // centralized law falls with theta, and theta = 15 nearly closes it
    // (measured: 1.65 at theta = 2, 7.1e-3 at 15)
    let num = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap();
    let gaps: Vec<(f64, f64)> = sweep
        .iter()
        .map(|e| (num(e, "theta"), num(e, "gap_mean")))
        .collect();
    assert!(sweep.iter().all(|e| e["diverged"] == 0), "{sweep:?}");
    assert!(
        gaps.windows(2).all(|w| w[0].0 < w[1].0 && w[1].1 < w[0].1),
        "{gaps:?}"
    );
    let (first, last) = (gaps[0].1, gaps[6].1);
    assert!((gaps[6].0 - 15.0).abs() < 1e-12);
    assert!(last.abs() < 0.05 * first, "{gaps:?}");
    // the traditional and the cover-based observers agree at theta = 15
    // (gaps -1.6e-2 and 5.7e-4), the cover-based with fewer states
    let b = &s["baseline_theta15"];
    assert_eq!(b["status"], "completed");
    assert!(
        (num(b, "gap") - num(b, "cover_gap")).abs() < 0.05 * first,
        "{b}"
    );
    assert!(num(b, "cover_states") < num(b, "states"));
}

#[test]
fn the_demo_takes_the_papers_mean_degree() {
    // the paper's networks: 59 edges each on 47 nodes (mean degree 2.5),
    // S_pc = 100/118; the demo's default
    let d = tmp("degree");
    let edges = |degree: Option<&str>| -> (u64, u64, f64) {
        let out = d.join(degree.unwrap_or("default"));
        let st = cbdo()
            .arg("demo")
            .args(degree.map(|g| ["--mean-degree", g]).into_iter().flatten())
            .args(["--initial-states", "1", "--no-baseline", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        let lines = std::fs::read_to_string(out.join("physical.csv"))
            .unwrap()
            .lines()
            .filter(|l| !l.starts_with('#'))
            .count() as u64;
        assert_eq!(s["physical_edges"].as_u64(), Some(lines));
        (
            lines,
            s["comm_edges"].as_u64().unwrap(),
            s["similarity"].as_f64().unwrap(),
        )
    };
    let (p, c, spc) = edges(None);
    assert_eq!((p, c), (59, 59));
    assert!((spc - 100.0 / 118.0).abs() <= 1e-12, "{spc}");
    let (p25, c25, _) = edges(Some("2.5"));
    let (p3, _, _) = edges(Some("3"));
    assert_eq!((p25, c25), (59, 59));
    assert!((69..=73).contains(&p3), "{p3}");
    let st = cbdo()
        .args(["demo", "--mean-degree", "1.5", "--out"])
        .arg(d.join("bad"))
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&st.stderr).contains("must be in [2, 22]"));
}

#[test]
fn the_pair_merge_cover_simulates_with_fewer_states_and_the_same_result() {
    let d = tmp("pm");
    let run = |cover: &str| -> (usize, serde_json::Value) {
        let f = d.join(format!("design-{cover}.json"));
        let st = cbdo()
            .args(["design", "--physical"])
            .arg(grids().join("case57.csv"))
            .arg("--comm")
            .arg(grids().join("case57.comm.csv"))
            .args(["--theta", "12", "--cover", cover, "--out"])
            .arg(&f)
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&f).unwrap()).unwrap();
        let states: usize = v["cover"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s.as_array().unwrap().len().pow(2))
            .sum();
        let out = d.join(format!("run-{cover}"));
        let st = cbdo()
            .arg("simulate")
            .arg(&f)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        (states, s)
    };
    let (paper_states, paper) = run("paper");
    let (pm_states, pm) = run("pair-merge");
    assert!(pm_states < paper_states, "{pm_states} vs {paper_states}");
    for s in [&paper, &pm] {
        assert_eq!(s["status"], "completed");
        assert!(s["observer_error_final"].as_f64().unwrap() < 1e-6);
    }
    // both track the same centralized reference from the same x(0)
    let num = |s: &serde_json::Value, k: &str| s[k].as_f64().unwrap();
    let (a, b) = (num(&pm, "I_xc"), num(&paper, "I_xc"));
    assert!((a - b).abs() <= 1e-9 * b.abs());
    // and the same result: the two observers cost the same to 0.5 % of the
    // gap to the centralized law (measured: 6.5e-4 of it at theta = 12)
    let gap = num(&paper, "I_xr") - b;
    let diff = (num(&pm, "I_xr") - num(&paper, "I_xr")).abs();
    assert!(
        gap > 0.0 && diff <= 5e-3 * gap,
        "I_xr differ by {diff:e}, gap {gap:e}"
    );
}

/// `cbdo simulate ... | head -1`: a reader that closes the pipe early ends
/// the program quietly instead of in a panic (exit code 101).
#[test]
fn a_closed_stdout_is_not_a_panic() {
    let d = tmp("pipe");
    let des = design(&d, "7");
    let mut child = cbdo()
        .arg("simulate")
        .arg(&des)
        .arg("--out")
        .arg(d.join("run"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // close the read end before the program writes its summary
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(out.status.code(), Some(0), "{err}");
}

#[test]
fn the_restart_on_huge_pages_keeps_arguments_streams_exit_code_and_results() {
    // without GLIBC_TUNABLES cbdo starts itself again with it set (where
    // glibc and transparent huge pages allow); with it set (even empty) it
    // does not: the two must be indistinguishable but for speed
    let d = tmp("thp");
    let f = design(&d, "9");
    let run = |tunables: Option<&str>, out: &str| {
        let mut c = cbdo();
        c.arg("simulate")
            .arg(&f)
            .arg("--out")
            .arg(d.join(out))
            .args(["--samples", "21"]);
        match tunables {
            Some(v) => c.env("GLIBC_TUNABLES", v),
            None => c.env_remove("GLIBC_TUNABLES"),
        };
        let o = c.output().unwrap();
        let csv = std::fs::read_to_string(d.join(out).join("trajectory.csv")).unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
            csv,
        )
    };
    let (code_a, out_a, csv_a) = run(None, "restarted");
    let (code_b, out_b, csv_b) = run(Some(""), "as_is");
    assert_eq!(code_a, Some(0));
    assert_eq!(code_a, code_b);
    assert_eq!(csv_a, csv_b, "the same trajectory, bit for bit");
    // the report names its output folder and the time taken: the same
    // but for those
    let report = |s: &str, folder: &str| -> Vec<String> {
        s.replace(folder, "DIR")
            .lines()
            .map(|l| {
                l.split("; ")
                    .filter(|p| !p.ends_with(" ms"))
                    .collect::<Vec<_>>()
                    .join("; ")
            })
            .collect()
    };
    assert_eq!(report(&out_a, "restarted"), report(&out_b, "as_is"));
    assert!(out_a.contains("I_xr = "), "{out_a}");
    // a refused call keeps its exit code and message through the restart
    let bad = cbdo()
        .env_remove("GLIBC_TUNABLES")
        .args(["simulate", "no-such-design.json"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("no-such-design.json"));
}

/// A coupling gain beyond what double precision simulates efficiently is
/// written, with a warning; the usual range gives none.
#[test]
fn huge_coupling_gain_is_warned_about() {
    let d = tmp("huge-g");
    let run = |theta: &str| {
        cbdo()
            .args(["design", "--physical"])
            .arg(grids().join("case14.csv"))
            .arg("--comm")
            .arg(grids().join("case14.comm.csv"))
            .args(["--theta", theta, "--out"])
            .arg(d.join(format!("d{theta}.json")))
            .output()
            .unwrap()
    };
    let st = run("100000");
    assert!(st.status.success());
    let e = String::from_utf8_lossy(&st.stderr);
    assert!(e.contains("warning: coupling gain g = 1.00e17"), "{e}");
    let st = run("1000");
    assert!(st.status.success());
    let e = String::from_utf8_lossy(&st.stderr);
    assert!(!e.contains("warning"), "{e}");
}

/// `cbdo design` writes Theorem 1's condition (MODEL.md §4) into the design
/// file and prints it: on the 47-node fixture networks, the values of the
/// independent scipy computation (closed-loop/tests/fixtures/scipy/
/// theorem1.py), `gamma_min` null because `D(15) < 0`.
#[test]
fn design_reports_theorem_1s_bound() {
    let dir = tmp("theorem1");
    let fx = Path::new(env!("CARGO_MANIFEST_DIR")).join("../closed-loop/tests/fixtures/scipy");
    let out = dir.join("d.json");
    let o = common::cbdo()
        .args(["design", "--physical"])
        .arg(fx.join("demo47.csv"))
        .arg("--comm")
        .arg(fx.join("demo47.comm.csv"))
        .args(["--theta", "15", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let d: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let r: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(fx.join("paper47_theta15.theorem1.json")).unwrap(),
    )
    .unwrap();
    let (ours, theirs) = (
        d["theta_min"].as_f64().unwrap(),
        r["theta_min"].as_f64().unwrap(),
    );
    assert!((ours - theirs).abs() <= 1e-8 * theirs, "{ours} {theirs}");
    assert!(d["gamma_min"].is_null() && d["gamma_margin"].is_null());
    assert!(d["theorem1"]["d"].as_f64().unwrap() < 0.0);
    assert!(
        stdout.contains(&format!("theta_min = {ours:.4e}"))
            && stdout.contains("sufficient, not necessary"),
        "{stdout}"
    );
    // above theta_min the condition holds, and the margin is reported
    let o = common::cbdo()
        .args(["design", "--physical"])
        .arg(fx.join("demo47.csv"))
        .arg("--comm")
        .arg(fx.join("demo47.comm.csv"))
        .args(["--theta", "3e6", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let d: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let (g, gm) = (
        d["gamma"].as_f64().unwrap(),
        d["gamma_min"].as_f64().unwrap(),
    );
    assert!(g > gm && (d["gamma_margin"].as_f64().unwrap() - g / gm).abs() <= 1e-9 * g / gm);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `cbdo design --controller`: the truncated LQR and the localized LQR
/// replace the decoupling gains, say what the truncation costs, and run;
/// bad values are refused.
#[test]
fn design_takes_the_lqr_controllers() {
    let dir = tmp("controllers");
    let run = |ctl: &str, out: &Path| {
        common::cbdo()
            .args(["design", "--physical"])
            .arg(grids().join("case14.csv"))
            .arg("--comm")
            .arg(grids().join("case14.comm.csv"))
            .args(["--theta", "7", "--controller", ctl, "--out"])
            .arg(out)
            .output()
            .unwrap()
    };
    let k_of = |p: &Path| {
        let d: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
        (
            d["K"].clone(),
            d["provenance"]["controller"].as_str().unwrap().to_string(),
        )
    };
    let dec = dir.join("dec.json");
    assert!(run("decoupling", &dec).status.success());
    for ctl in ["lqr", "localized-lqr:2"] {
        let f = dir.join(format!("{}.json", ctl.replace(':', "_")));
        let o = run(ctl, &f);
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{ctl}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        if ctl == "lqr" {
            assert!(
                stdout.contains("truncated to the physical neighbours"),
                "{stdout}"
            );
        }
        let (k, name) = k_of(&f);
        assert_eq!(name, ctl);
        assert_ne!(k, k_of(&dec).0, "{ctl}: the gains are the decoupling ones");
        let s = common::cbdo()
            .arg("simulate")
            .arg(&f)
            .arg("--out")
            .arg(dir.join(format!("s_{}", ctl.replace(':', "_"))))
            .output()
            .unwrap();
        assert!(
            s.status.success(),
            "{ctl}: {}",
            String::from_utf8_lossy(&s.stderr)
        );
        let sum: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(format!("s_{}/summary.json", ctl.replace(':', "_"))))
                .unwrap(),
        )
        .unwrap();
        assert_eq!(sum["status"], "completed");
        assert!(
            sum["observer_error_final"].as_f64().unwrap() < 1e-9,
            "{sum}"
        );
    }
    for bad in ["lqr2", "localized-lqr:0", "localized-lqr:x"] {
        let o = run(bad, &dir.join("bad.json"));
        assert_eq!(o.status.code(), Some(2), "{bad}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The plots are drawn from a refined sample grid (at least 10,001
/// points, the requested samples among them): the same figures whatever
/// `--samples` is, while the CSV files hold exactly the requested rows at
/// the requested times.
#[test]
fn plots_do_not_depend_on_the_samples_asked_for() {
    let d = tmp("plots");
    let f = design(&d, "9");
    let svg = |samples: &str| -> (String, String, usize) {
        let out = d.join(format!("s{samples}"));
        let st = cbdo()
            .arg("simulate")
            .arg(&f)
            .args(["--samples", samples, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
        let times: Vec<String> = csv
            .lines()
            .skip(1)
            .map(|l| l.split(',').next().unwrap().to_string())
            .collect();
        (
            std::fs::read_to_string(out.join("trajectory.svg")).unwrap()
                + &std::fs::read_to_string(out.join("observer_error.svg")).unwrap(),
            times.join(" "),
            times.len(),
        )
    };
    let (a, ta, na) = svg("11");
    let (b, tb, nb) = svg("201");
    assert_eq!((na, nb), (11, 201));
    assert!(a == b, "the figures differ between --samples 11 and 201");
    assert_eq!(ta, "0 1 2 3 4 5 6 7 8 9 10");
    assert!(
        tb.starts_with("0 0.05 0.1 0.15 0.2 ") && tb.ends_with(" 9.95 10"),
        "{tb}"
    );
}

/// `cbdo design --adaptive` writes MODEL.md §4a's key, `cbdo simulate`
/// integrates the gains and reports them, `cbdo run` refuses the design,
/// and bad parameters are refused.
#[test]
fn adaptive_coupling_from_design_to_summary() {
    let dir = tmp("adaptive");
    let out = dir.join("d.json");
    let design = |adaptive: &str| {
        cbdo()
            .args(["design", "--physical"])
            .arg(grids().join("case14.csv"))
            .arg("--comm")
            .arg(grids().join("case14.comm.csv"))
            .args(["--theta", "5", "--adaptive", adaptive, "--out"])
            .arg(&out)
            .output()
            .unwrap()
    };
    let o = design("10:0.5");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("adaptive coupling: kappa = 10, g0 = 0.5"));
    let d: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(d["adaptive"], serde_json::json!({"kappa": 10.0, "g0": 0.5}));
    let members: u64 = d["cover"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_array().unwrap().len() as u64)
        .sum();
    let run = dir.join("run");
    let o = cbdo()
        .arg("simulate")
        .arg(&out)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["adaptive_gains"].as_u64(), Some(members));
    let (max, mean) = (
        s["adaptive_gain_max"].as_f64().unwrap(),
        s["adaptive_gain_mean"].as_f64().unwrap(),
    );
    assert!(max >= mean && mean > 0.5, "{max} {mean}");
    assert!(s["observer_error_final"].as_f64().unwrap() < 1e-3);
    assert!(String::from_utf8_lossy(&o.stdout).contains(&format!("max {max:.4e}")));
    let o = cbdo()
        .arg("run")
        .arg(&out)
        .args(["--period", "0.001", "--out"])
        .arg(dir.join("agents"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("adaptive coupling"));
    assert!(!dir.join("agents").exists());
    for bad in ["0", "-2", "1:-1", "x"] {
        let o = design(bad);
        assert_eq!(o.status.code(), Some(2), "{bad}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("--adaptive"),
            "{bad}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--plot-points` changes what the plots are drawn from and nothing
/// else: the same integration (steps, I_xr, I_xc to the bit), the same
/// CSV files up to the last bits of the dense output at the requested
/// times, fewer points in the figures; out of range it is refused.
#[test]
fn plot_points_change_only_the_figures() {
    let d = tmp("plotpoints");
    let f = design(&d, "9");
    let sim = |extra: &[&str], out: &str| {
        let out = d.join(out);
        let st = cbdo()
            .arg("simulate")
            .arg(&f)
            .args(["--samples", "11", "--out"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap();
        (st, out)
    };
    let (st, fine) = sim(&[], "fine");
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let (st, coarse) = sim(&["--plot-points", "11"], "coarse");
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let summary = |dir: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
    };
    let (a, b) = (summary(&fine), summary(&coarse));
    for key in ["I_xr", "I_xc", "t_stop"] {
        assert_eq!(
            a[key].as_f64().unwrap().to_bits(),
            b[key].as_f64().unwrap().to_bits(),
            "{key}"
        );
    }
    assert_eq!(a["integrator"], b["integrator"]);
    assert!(a["integrator"]["steps"].as_u64().unwrap() > 10);
    for csv in ["trajectory.csv", "observer_error.csv"] {
        let (x, y) = (
            std::fs::read_to_string(fine.join(csv)).unwrap(),
            std::fs::read_to_string(coarse.join(csv)).unwrap(),
        );
        let (x, y): (Vec<&str>, Vec<&str>) = (x.lines().collect(), y.lines().collect());
        assert_eq!(x.len(), 12, "{csv}");
        assert_eq!(x.len(), y.len(), "{csv}");
        assert_eq!(x[0], y[0]);
        for (lx, ly) in x[1..].iter().zip(&y[1..]) {
            let vx: Vec<f64> = lx.split(',').map(|v| v.parse().unwrap()).collect();
            let vy: Vec<f64> = ly.split(',').map(|v| v.parse().unwrap()).collect();
            assert_eq!(vx[0].to_bits(), vy[0].to_bits(), "{csv}: the times");
            let scale = vx.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (p, q) in vx.iter().zip(&vy) {
                assert!((p - q).abs() <= 1e-12 * scale, "{csv}: {lx} against {ly}");
            }
        }
    }
    let size = |dir: &Path| {
        std::fs::read_to_string(dir.join("observer_error.svg"))
            .unwrap()
            .len()
    };
    assert!(
        size(&fine) > size(&coarse) + 1000,
        "{} against {}",
        size(&fine),
        size(&coarse)
    );
    let (st, _) = sim(&["--plot-points", "1"], "refused");
    assert_eq!(st.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&st.stderr).contains("--plot-points"));
}

/// `cbdo design` keeps the report drawing's layout in the design file;
/// `cbdo simulate` draws the networks there, the same picture as when it
/// lays them out itself (the key removed).
#[test]
fn the_design_files_layout_is_the_drawings() {
    let d = tmp("layout");
    let f = design(&d, "9");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&f).unwrap()).unwrap();
    let layout = v["layout"].as_array().expect("a layout key").clone();
    assert_eq!(layout.len(), 14);
    assert!(layout.iter().all(|p| {
        let p = p.as_array().unwrap();
        p.len() == 2 && p.iter().all(|x| (0.0..=1.0).contains(&x.as_f64().unwrap()))
    }));
    v.as_object_mut().unwrap().remove("layout");
    let bare = d.join("bare.json");
    std::fs::write(&bare, v.to_string()).unwrap();
    // a layout that is not the drawing's: the report must change
    let moved = d.join("moved.json");
    v["layout"] = serde_json::json!(vec![[0.5, 0.5]; 14]);
    std::fs::write(&moved, v.to_string()).unwrap();
    let figure = |file: &Path, out: &str| -> String {
        let out = d.join(out);
        let st = cbdo()
            .arg("simulate")
            .arg(file)
            .args(["--samples", "11", "--plot-points", "11", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        let html = std::fs::read_to_string(out.join("report.html")).unwrap();
        // the network drawing, an image in the page
        let tag = "<img alt=\"The physical and communication networks";
        let start = html.find(tag).expect("a drawing");
        let end = start + html[start..].find('>').unwrap();
        html[start..end].to_string()
    };
    let (kept, laid_out, wrong) = (
        figure(&f, "kept"),
        figure(&bare, "bare"),
        figure(&moved, "moved"),
    );
    assert_eq!(kept, laid_out);
    assert_ne!(kept, wrong);
}

/// `--method exp` (exponential spans on the linear pieces) gives the BDF's
/// result to its accuracy, and says that it used spans.
#[test]
fn the_exponential_method_agrees_with_the_bdf() {
    let d = tmp("exp");
    let f = design(&d, "6");
    let run = |method: &str| -> serde_json::Value {
        let out = d.join(format!("run-{method}"));
        let st = cbdo()
            .arg("simulate")
            .arg(&f)
            .args(["--method", method, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
    };
    let (bdf, exp) = (run("bdf"), run("exp"));
    let num = |s: &serde_json::Value, k: &str| s[k].as_f64().unwrap();
    for k in ["I_xr", "I_xc"] {
        let (a, b) = (num(&exp, k), num(&bdf, k));
        assert!((a - b).abs() <= 1e-7 * b.abs(), "{k}: {a} vs {b}");
    }
    assert_eq!(exp["status"], "completed");
    let spans = |s: &serde_json::Value| {
        s.pointer("/integrator/exponential_spans")
            .and_then(serde_json::Value::as_u64)
    };
    assert_eq!(spans(&bdf), Some(0), "{bdf}");
    assert!(spans(&exp).is_some_and(|n| n >= 1), "{exp}");
}
