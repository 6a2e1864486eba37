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
