//! The exit-code contract (0 success, 2 bad input or unwritable output,
//! 3 diverged, 4 numerical failure, 5 distributed-run failure) and outputs
//! that are all or nothing, on the mistakes users make.

use std::path::{Path, PathBuf};

mod common;

use common::{cbdo, grids};

fn tmp(name: &str) -> common::Scratch {
    common::tmp("inputs", name)
}

fn design(dir: &Path) -> PathBuf {
    let out = dir.join("design.json");
    let st = cbdo()
        .args(["design", "--physical"])
        .arg(grids().join("case14.csv"))
        .arg("--comm")
        .arg(grids().join("case14.comm.csv"))
        .args(["--theta", "5", "--out"])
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

/// Runs `cbdo args`, expects exit code 2 and every `needle` in stderr.
fn refused(args: &[&str], needles: &[&str]) {
    let o = cbdo().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: {err}");
    }
    assert!(!err.contains("panicked"), "{args:?}: {err}");
}

#[test]
fn numeric_options_are_checked_when_parsed() {
    let dir = tmp("numeric");
    let d = design(&dir);
    let d = d.to_str().unwrap();
    let p = grids().join("case14.csv");
    let c = grids().join("case14.comm.csv");
    let (p, c) = (p.to_str().unwrap(), c.to_str().unwrap());
    let out = dir.join("x.json");
    let out = out.to_str().unwrap();
    let design_args = |extra: &[&'static str]| {
        let mut v = vec!["design", "--physical", p, "--comm", c, "--out", out];
        v.extend_from_slice(extra);
        v
    };
    refused(&design_args(&["--theta", "inf"]), &["--theta", "finite"]);
    refused(
        &design_args(&["--theta", "1e308"]),
        &["--theta", "[1, 1e8]"],
    );
    refused(&design_args(&["--gamma", "-1"]), &["--gamma", "positive"]);
    refused(&design_args(&["--gamma", "0"]), &["--gamma", "positive"]);
    refused(&design_args(&["--gamma", "nan"]), &["--gamma", "finite"]);
    refused(&design_args(&["--gamma", "1e308"]), &["--gamma", "1e30"]);
    refused(&design_args(&["--saturation", "inf"]), &["--saturation"]);
    refused(&design_args(&["--t-end", "inf"]), &["--t-end"]);
    let sim = |extra: &[&'static str]| {
        let mut v = vec!["simulate", d, "--out", dir.to_str().unwrap()];
        v.extend_from_slice(extra);
        v
    };
    refused(&sim(&["--samples", "18446744073709551615"]), &["--samples"]);
    refused(&sim(&["--samples", "1000000000000"]), &["--samples"]);
    refused(&sim(&["--rtol", "inf"]), &["--rtol"]);
    refused(&sim(&["--atol", "inf"]), &["--atol"]);
    refused(
        &sim(&["--method", "rk4", "--rk4-step", "inf"]),
        &["--rk4-step"],
    );
    refused(
        &["generate", "--nodes", "4294967295", "--out-prefix", out],
        &["--nodes"],
    );
    refused(
        &[
            "cover",
            "--physical",
            p,
            "--comm",
            c,
            "--n",
            "18446744073709551615",
        ],
        &["--n"],
    );
    refused(
        &["cover", "--physical", p, "--comm", c, "--objective", "max"],
        &["--objective max does nothing"],
    );
    // a run estimated beyond the memory allowed is refused before it starts
    let o = cbdo()
        .args(["simulate", d, "--max-memory", "1", "--out"])
        .arg(dir.join("mem"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("needs about") && err.contains("--max-memory (1 MB)"),
        "{err}"
    );
    assert!(!dir.join("mem").exists());
    // none of them wrote anything
    assert!(!Path::new(out).exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn design_files_that_would_panic_or_allocate_are_refused_by_key() {
    let dir = tmp("design-files");
    let d = design(&dir);
    let good: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&d).unwrap()).unwrap();
    let cases: Vec<(&str, serde_json::Value, &str)> = vec![
        ("m", serde_json::json!(1u64 << 40), "key \"m\""),
        ("m", serde_json::json!(1u64 << 63), "key \"m\""),
        (
            "format",
            serde_json::json!("é".repeat(60)),
            "key \"format\"",
        ),
        (
            "cover",
            serde_json::json!([[0, "é".repeat(60)]]),
            "key \"cover\"",
        ),
        ("saturation", serde_json::json!(1e308), "key \"saturation\""),
        ("x0", serde_json::json!(-1e308), "key \"x0\""),
        ("t_end", serde_json::json!(1e300), "key \"t_end\""),
        ("coupling", serde_json::json!(-5.0), "key \"coupling\""),
    ];
    for (key, value, needle) in cases {
        let mut v = good.clone();
        v[key] = value;
        let f = dir.join("bad.json");
        std::fs::write(&f, v.to_string()).unwrap();
        let o = cbdo()
            .arg("simulate")
            .arg(&f)
            .arg("--out")
            .arg(dir.join("o"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{key}: {err}");
        assert!(err.contains(needle) && err.len() < 400, "{key}: {err}");
        assert!(
            !dir.join("o").exists(),
            "{key}: a failed run left its folder"
        );
    }
    // text-level mistakes: a repeated key, a repeated set, a zero block
    let text = good.to_string();
    let dup_key = text.replacen("{\"A\":", "{\"t_end\":3.0,\"A\":", 1);
    let sets = good["cover"].as_array().unwrap();
    let mut v = good.clone();
    v["cover"] = serde_json::Value::Array(sets.iter().chain(sets.iter()).cloned().collect());
    let dup_set = v.to_string();
    let mut v = good.clone();
    // nodes 0 and 13 of case14 are not physical neighbours
    v["A"]
        .as_array_mut()
        .unwrap()
        .push(serde_json::json!({"i": 0, "j": 13, "value": [[0.0, 0.0], [0.0, 0.0]]}));
    let zero_block = v.to_string();
    for (name, text, needle) in [
        ("key", dup_key, "the key \"t_end\" appears twice"),
        ("set", dup_set, "the same set as \"cover\"[0]"),
        ("zero", zero_block, "A_(0,13) is all zero"),
    ] {
        assert!(text.len() > 100, "{name}: the mutation did not apply");
        let f = dir.join("bad.json");
        std::fs::write(&f, &text).unwrap();
        let o = cbdo()
            .arg("simulate")
            .arg(&f)
            .arg("--out")
            .arg(dir.join("o"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(needle), "{name}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_failed_write_leaves_the_previous_outputs_and_no_new_folder() {
    let dir = tmp("atomic");
    let d = design(&dir);
    let out = dir.join("out");
    let ok = cbdo()
        .arg("simulate")
        .arg(&d)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(ok.status.success());
    let before = std::fs::read(out.join("trajectory.csv")).unwrap();
    // summary.json cannot be written (a folder is in its place); the run
    // with other samples must not replace trajectory.csv
    std::fs::remove_file(out.join("summary.json")).unwrap();
    std::fs::create_dir(out.join("summary.json")).unwrap();
    let o = cbdo()
        .arg("simulate")
        .arg(&d)
        .args(["--samples", "11", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("summary.json"), "{err}");
    let after = std::fs::read(out.join("trajectory.csv")).unwrap();
    assert!(after == before, "trajectory.csv was replaced");
    let leftovers: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with(".cbdo-"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    // a folder that a failed command created is removed again
    let fresh = dir.join("new/deeper");
    let o = cbdo()
        .arg("simulate")
        .arg(dir.join("missing.json"))
        .arg("--out")
        .arg(&fresh)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(!dir.join("new").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn generate_appends_to_a_dotted_prefix_and_writes_both_files_or_neither() {
    let dir = tmp("generate");
    let prefix = dir.join("net.v2");
    let o = cbdo()
        .args(["generate", "--nodes", "20", "--out-prefix"])
        .arg(&prefix)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.join("net.v2.csv").exists() && dir.join("net.v2.comm.csv").exists());
    assert!(!dir.join("net.csv").exists());
    // the communication file cannot be written: neither is
    let p2 = dir.join("b");
    std::fs::create_dir(dir.join("b.comm.csv")).unwrap();
    let o = cbdo()
        .args(["generate", "--nodes", "20", "--out-prefix"])
        .arg(&p2)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("b.comm.csv"), "{err}");
    assert!(!dir.join("b.csv").exists(), "a mismatched pair was left");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Messages that name what is wrong: `--nodes` when it disconnects the
/// communication network, the physical file for its own out-of-range id, a
/// warning for an empty physical file; CR-only files and a BOM read as
/// lines.
#[test]
fn network_messages_name_the_cause() {
    let dir = tmp("networks");
    let p = grids().join("case14.csv");
    let c = grids().join("case14.comm.csv");
    let cover = |phys: &Path, comm: &Path, extra: &[&str]| {
        cbdo()
            .args(["cover", "--physical"])
            .arg(phys)
            .arg("--comm")
            .arg(comm)
            .args(extra)
            .output()
            .unwrap()
    };
    let o = cover(&p, &c, &["--nodes", "15"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        err.contains("not connected") && err.contains("--nodes 15"),
        "{err}"
    );
    let bad = dir.join("p.csv");
    std::fs::write(&bad, "0,1\n1,20\n").unwrap();
    let o = cover(&bad, &c, &["--nodes", "14"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        err.contains("p.csv") && err.contains("node id 20") && !err.contains("comm.csv"),
        "{err}"
    );
    let empty = dir.join("empty.csv");
    std::fs::write(&empty, "# nothing\n").unwrap();
    let o = cover(&empty, &c, &[]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no edges"));
    // the same pair with CR-only line endings and a BOM: the same cover
    let text = std::fs::read_to_string(&p).unwrap();
    let cr = dir.join("cr.csv");
    let mut bytes = b"\xEF\xBB\xBF".to_vec();
    bytes.extend(text.replace("\r\n", "\n").replace('\n', "\r").bytes());
    std::fs::write(&cr, bytes).unwrap();
    let a = cover(&p, &c, &[]);
    let b = cover(&cr, &c, &[]);
    assert!(
        a.status.success() && b.status.success(),
        "{}",
        String::from_utf8_lossy(&b.stderr)
    );
    let sets = |o: &std::process::Output| {
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter(|l| l.contains("physical") || l.contains("max"))
            .map(str::to_string)
            .collect::<Vec<_>>()
    };
    assert_eq!(sets(&a), sets(&b));
    assert!(!sets(&a).is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A device is written directly, never renamed over: `/dev/full` gives
/// exit code 2 naming it and stays a device.
#[cfg(unix)]
#[test]
fn a_device_output_is_written_in_place_and_named_on_failure() {
    use std::os::unix::fs::FileTypeExt;
    let full = Path::new("/dev/full");
    if !full.exists() {
        return;
    }
    let o = cbdo()
        .args(["design", "--physical"])
        .arg(grids().join("case14.csv"))
        .arg("--comm")
        .arg(grids().join("case14.comm.csv"))
        .args(["--out", "/dev/full"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("/dev/full"), "{err}");
    assert!(std::fs::metadata(full)
        .unwrap()
        .file_type()
        .is_char_device());
}
