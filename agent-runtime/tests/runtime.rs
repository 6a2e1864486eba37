//! The agent runtime against the closed loop it samples (MODEL.md §9).

use agent_runtime::{run, Crash, FaultSpec, InProcess, RunSettings, RunStatus};
use closed_loop::design_file::Design;
use closed_loop::integrate::Bdf;
use closed_loop::scenario::run_design;

fn fixture(name: &str) -> Design {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../closed-loop/tests/fixtures/scipy/"
    );
    let text = std::fs::read_to_string(format!("{path}{name}")).unwrap();
    Design::parse(&text).unwrap()
}

fn settings(period: f64, samples: usize) -> RunSettings {
    RunSettings {
        period,
        samples,
        ..RunSettings::default()
    }
}

fn max_diff(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(u, v)| (u - v).abs()))
        .fold(0.0, f64::max)
}

/// As `h -> 0` without faults the sampled loop tends to the continuous
/// one at first order: halving `h` halves the trajectory's distance to
/// `cbdo simulate`'s.
#[test]
fn the_sampled_loop_converges_to_the_continuous_one_at_first_order() {
    let mut design = fixture("paper12_theta5.json");
    design.t_end = 2.0;
    let reference = run_design(&design, &Bdf::default(), 21).unwrap();
    let mut errors = Vec::new();
    for h in [4e-4, 2e-4, 1e-4] {
        let out = run(&design, &settings(h, 21), &mut InProcess, &mut |_| {}).unwrap();
        assert_eq!(out.status, RunStatus::Completed);
        errors.push(max_diff(&out.plant, &reference.distributed.plant));
    }
    eprintln!("errors {errors:?}");
    for w in errors.windows(2) {
        let ratio = w[0] / w[1];
        assert!((1.7..2.6).contains(&ratio), "errors {errors:?}");
    }
    assert!(errors[2] < 1e-2, "errors {errors:?}");
}

#[test]
fn the_loss_rate_is_what_was_asked_and_bytes_are_counted_per_message() {
    let mut design = fixture("paper12_theta5.json");
    design.t_end = 1.0;
    let mut s = settings(1e-3, 11);
    s.faults = FaultSpec {
        loss: 0.1,
        seed: 4,
        ..FaultSpec::default()
    };
    let out = run(&design, &s, &mut InProcess, &mut |_| {}).unwrap();
    let t = &out.traffic;
    let rate = t.lost as f64 / t.sent as f64;
    let sd = (0.1f64 * 0.9 / t.sent as f64).sqrt();
    assert!(
        (rate - 0.1).abs() < 4.5 * sd,
        "rate {rate} of {} messages",
        t.sent
    );
    // every message carries n |O_p| numbers of 8 bytes
    let n = design.sys.n() as u64;
    let per_sample: u64 = (0..design.sys.nodes())
        .map(|l| {
            design
                .cover
                .memberships(l)
                .iter()
                .map(|&p| {
                    let s = design.cover.set(p as usize);
                    let nb = design
                        .comm
                        .neighbors(l)
                        .iter()
                        .filter(|j| s.binary_search(j).is_ok())
                        .count() as u64;
                    8 * n * s.len() as u64 * nb
                })
                .sum::<u64>()
        })
        .sum();
    let bytes: u64 = t.bytes.iter().map(|b| b.1).sum();
    assert_eq!(bytes, per_sample * out.samples_done);
}

#[test]
fn a_seeded_run_repeats_to_the_bit_and_another_seed_differs() {
    let mut design = fixture("paper12_theta5.json");
    design.t_end = 0.5;
    let mut s = settings(1e-3, 6);
    s.faults = FaultSpec {
        loss: 0.3,
        delay: 2e-3,
        jitter: 3e-3,
        seed: 11,
        crashes: vec!["3@0.1..0.2".parse::<Crash>().unwrap()],
    };
    let a = run(&design, &s, &mut InProcess, &mut |_| {}).unwrap();
    let b = run(&design, &s, &mut InProcess, &mut |_| {}).unwrap();
    assert_eq!(a.i_xr.to_bits(), b.i_xr.to_bits());
    assert_eq!(a.plant, b.plant);
    s.faults.seed = 12;
    let c = run(&design, &s, &mut InProcess, &mut |_| {}).unwrap();
    assert_ne!(a.i_xr.to_bits(), c.i_xr.to_bits());
}

/// Steps a group and plant by hand through a crash of agent `j` on
/// `[k1, k2)`: its neighbours keep its last message, and a cold restart
/// puts its estimates back at their initial values.
#[test]
fn a_crashed_agent_s_neighbours_hold_its_last_message_and_a_cold_restart_resets_it() {
    let design = fixture("paper12_theta5.json");
    let h = 1e-2;
    let (k1, k2) = (20u64, 40u64);
    let j = 3usize;
    let mut s = settings(h, 11);
    s.faults.crashes = vec![format!("{j}@{}..{}", k1 as f64 * h, k2 as f64 * h)
        .parse::<Crash>()
        .unwrap()];
    let (_, mut group, mut plant) = agent_runtime::runtime::build(&design, &s).unwrap();
    // a neighbour of j sharing a set with it
    let (l, p) = design
        .comm
        .neighbors(j)
        .iter()
        .find_map(|&l| {
            design
                .cover
                .memberships(j)
                .iter()
                .find(|&&p| design.cover.set(p as usize).binary_search(&l).is_ok())
                .map(|&p| (l as usize, p as usize))
        })
        .expect("a neighbour in a shared set");
    let z0 = group.agents()[j].model().z0.clone();
    for k in 0..=k2 {
        group.begin(k);
        if k == k2 {
            assert_eq!(group.agents()[j].state(), &z0[..], "cold restart");
            break;
        }
        for (a, u) in group.controls(k) {
            plant.set_input(a, &u);
        }
        let out = group.outgoing(k);
        assert_eq!(
            out.iter().any(|e| e.from as usize == j),
            k < k1,
            "sample {k}"
        );
        group.deliver(k, out);
        let before = group.agents()[j].state().to_vec();
        group.update(k, &|a| plant.output(a));
        if k >= k1 {
            assert_eq!(group.agents()[j].state(), &before[..], "frozen at {k}");
        }
        plant.advance(h);
        let held = group.agents()[l].held_stamp(p, j as u32);
        assert_eq!(held, Some(k.min(k1 - 1)), "sample {k}");
    }
}

#[test]
fn bad_settings_are_refused_with_the_option_named() {
    let design = fixture("paper12_theta5.json");
    let cases: Vec<(RunSettings, &str)> = vec![
        (settings(0.0, 11), "--period"),
        (settings(3e-3, 11), "does not divide"),
        (settings(1e-2, 7), "--samples"),
        (
            RunSettings {
                faults: FaultSpec {
                    loss: 1.0,
                    ..FaultSpec::default()
                },
                ..settings(1e-2, 11)
            },
            "--loss",
        ),
        (
            RunSettings {
                faults: FaultSpec {
                    delay: -1e-3,
                    ..FaultSpec::default()
                },
                ..settings(1e-2, 11)
            },
            "--delay",
        ),
        (
            RunSettings {
                faults: FaultSpec {
                    crashes: vec!["12@1..2".parse().unwrap()],
                    ..FaultSpec::default()
                },
                ..settings(1e-2, 11)
            },
            "12 agents",
        ),
    ];
    for (s, want) in cases {
        let e = run(&design, &s, &mut InProcess, &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains(want), "{e} (wanted {want})");
    }
}
