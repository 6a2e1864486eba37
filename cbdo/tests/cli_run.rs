//! `cbdo run`: the in-process and the Zenoh transports give the same bits;
//! bad options exit 2; no process is left behind.

mod common;

use common::{cbdo, tmp};
use std::path::{Path, PathBuf};

fn design(dir: &Path) -> PathBuf {
    let src = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../closed-loop/tests/fixtures/scipy/paper12_theta5.json");
    let d = dir.join("design.json");
    std::fs::copy(src, &d).unwrap();
    d
}

fn run(dir: &Path, d: &Path, out: &str, extra: &[&str]) -> std::process::Output {
    cbdo()
        .arg("run")
        .arg(d)
        .args(["--period", "1e-2", "--samples", "11", "--out"])
        .arg(dir.join(out))
        .args(extra)
        .output()
        .unwrap()
}

/// The agent processes whose command line names `needle`: pid and command line.
fn agents_naming(needle: &str) -> Vec<(u32, String)> {
    let mut v = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        if let Ok(c) = std::fs::read(e.path().join("cmdline")) {
            let c = String::from_utf8_lossy(&c).replace('\0', " ");
            if c.contains(needle) && c.contains(" agent ") {
                v.push((pid, c));
            }
        }
    }
    v
}

/// The command lines of the agent processes that name `needle`.
fn processes_naming(needle: &str) -> Vec<String> {
    agents_naming(needle).into_iter().map(|p| p.1).collect()
}

#[test]
fn zenoh_in_two_and_three_processes_equals_the_in_process_run_bit_for_bit() {
    let dir = tmp("run", "zenoh");
    let d = design(&dir);
    for faults in [
        &[][..],
        &[
            "--loss",
            "0.2",
            "--delay",
            "2e-2",
            "--seed",
            "5",
            "--observer",
            "discrete",
        ][..],
    ] {
        let local = run(&dir, &d, "local", faults);
        assert!(
            local.status.success(),
            "{}",
            String::from_utf8_lossy(&local.stderr)
        );
        for procs in ["2", "3"] {
            let mut args = faults.to_vec();
            args.extend(["--transport", "zenoh", "--processes", procs]);
            let z = run(&dir, &d, "zenoh", &args);
            assert!(z.status.success(), "{}", String::from_utf8_lossy(&z.stderr));
            for f in ["trajectory.csv", "observer_error.csv"] {
                let a = std::fs::read(dir.join("local").join(f)).unwrap();
                let b = std::fs::read(dir.join("zenoh").join(f)).unwrap();
                assert!(
                    a == b,
                    "{f} differs with {procs} processes, faults {faults:?}"
                );
            }
            let s = |o: &str| -> serde_json::Value {
                serde_json::from_str(
                    &std::fs::read_to_string(dir.join(o).join("summary.json")).unwrap(),
                )
                .unwrap()
            };
            let (a, b) = (s("local"), s("zenoh"));
            for k in [
                "I_xr",
                "messages_sent",
                "messages_lost",
                "bytes_sent",
                "observer_error_final",
            ] {
                assert_eq!(a[k], b[k], "{k}");
            }
            assert_eq!(b["processes"], procs.parse::<u64>().unwrap() + 1);
        }
    }
    assert!(processes_naming(&dir.to_string_lossy()).is_empty());
}

#[test]
fn bad_run_options_exit_2_naming_the_option() {
    let dir = tmp("run", "bad");
    let d = design(&dir);
    for (args, want) in [
        (&["--delay", "-1"][..], "--delay"),
        (&["--loss", "1"][..], "--loss"),
        (&["--crash", "99@1..2"][..], "agents"),
        (&["--crash", "1@1..3", "--crash", "1@2..4"][..], "overlap"),
        (&["--crash", "1@3..2"][..], "T1 < T2"),
        (&["--samples", "7"][..], "--samples"),
    ] {
        let o = run(&dir, &d, "bad", args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
    }
    let o = cbdo()
        .arg("run")
        .arg(&d)
        .args(["--period", "3e-3"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("does not divide"));
}

#[test]
fn an_agent_whose_peers_never_come_times_out_naming_them() {
    let dir = tmp("run", "unreachable");
    let d = design(&dir);
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let t0 = std::time::Instant::now();
    let o = cbdo()
        .arg("agent")
        .arg(&d)
        .args(["--period", "1e-2", "--index", "1", "--processes", "1"])
        .args(["--listen", "tcp/127.0.0.1:0", "--timeout", "1"])
        .arg(format!("--connect=tcp/127.0.0.1:{port}"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("time-out of 1.0 s") && err.contains("process 0"),
        "{err}"
    );
    assert!(t0.elapsed().as_secs_f64() < 30.0);
}

/// Real time over Zenoh: paced by the clock, whatever has arrived is used
/// and the measured latency is reported; the run still completes and its
/// estimates converge.
#[test]
fn realtime_over_zenoh_is_paced_and_reports_its_latencies() {
    let dir = tmp("run", "realtime");
    let d = design(&dir);
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&d).unwrap()).unwrap();
    v["t_end"] = serde_json::json!(0.5);
    std::fs::write(&d, v.to_string()).unwrap();
    let t0 = std::time::Instant::now();
    let o = run(
        &dir,
        &d,
        "rt",
        &["--transport", "zenoh", "--processes", "2", "--realtime"],
    );
    let wall = t0.elapsed().as_secs_f64();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("rt").join("summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(s["status"], "completed");
    assert_eq!(s["samples_done"], 50);
    let r = &s["realtime"];
    // each message is received once, and on loopback nearly all in time
    // (one arriving after the last sample's window is never used)
    let (got, sent) = (
        r["messages"].as_u64().unwrap(),
        s["messages_sent"].as_u64().unwrap(),
    );
    assert!(got <= sent && 10 * got >= 9 * sent, "{got} of {sent}");
    assert!(r["mean_latency_samples"].as_f64().unwrap() >= 0.0);
    // paced: 50 samples of 10 ms cannot take less than half a second
    assert!(wall >= 0.5, "{wall}");
    assert!(processes_naming(&dir.to_string_lossy()).is_empty());
}

/// An agent process killed mid-run: the run names it, stops the others,
/// exits non-zero and leaves no process behind.
#[test]
fn an_agent_process_that_dies_mid_run_is_named_and_the_others_stopped() {
    let dir = tmp("run", "dies");
    let d = design(&dir);
    // 100,000 samples: long enough to be killed in the middle
    let child = cbdo()
        .arg("run")
        .arg(&d)
        .args(["--period", "1e-4", "--samples", "11", "--timeout", "2"])
        .args(["--transport", "zenoh", "--processes", "2", "--out"])
        .arg(dir.join("dies"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // wait for the agent processes to run, then kill the second one
    let needle = dir.to_string_lossy().to_string();
    let t0 = std::time::Instant::now();
    let victim = loop {
        let pids = agent_pids(&needle, "--index=2");
        if let Some(&p) = pids.first() {
            break p;
        }
        assert!(t0.elapsed().as_secs() < 30, "no agent process appeared");
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    std::thread::sleep(std::time::Duration::from_millis(300));
    let killed = std::process::Command::new("kill")
        .args(["-9", &victim.to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("agent process 2"), "{err}");
    assert!(processes_naming(&needle).is_empty());
}

/// The pids of the agent processes whose command line names `needle` and `arg`.
fn agent_pids(needle: &str, arg: &str) -> Vec<u32> {
    agents_naming(needle)
        .into_iter()
        .filter(|p| p.1.contains(arg))
        .map(|p| p.0)
        .collect()
}
