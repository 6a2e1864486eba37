//! The AVX2 versions of the integration's hot loops give the bits of the
//! baseline ones (`closed_loop::wide`). A test binary of its own: it turns
//! the wide versions off and on for the whole process.

use closed_loop::integrate::Bdf;
use closed_loop::scenario::{example, CoverKind};
use closed_loop::simulate::{simulate_loop, SimulationResult, SimulationSettings};

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn run(wide: bool, nodes: usize) -> SimulationResult {
    closed_loop::wide::set_enabled(wide);
    assert_eq!(
        closed_loop::wide::active(),
        wide && is_x86_feature_detected_avx2()
    );
    let sc = example(nodes, 0.85, CoverKind::Paper, 2).unwrap();
    let cl = sc.assemble(15.0).unwrap();
    let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
    let s = SimulationSettings {
        t_end: 3.0,
        samples: 301,
        ..Default::default()
    };
    simulate_loop(&cl, &z0, &s, &Bdf::default()).unwrap()
}

fn is_x86_feature_detected_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Through a saturation window, with the block solver, the switch
/// location and the recorder, on one thread and (300 nodes) on the
/// team: every sample, the performance index, the
/// observer error and the statistics are equal bit for bit. On a
/// processor without AVX2 both runs take the baseline loops (and the test
/// says so).
#[test]
fn the_wide_loops_change_no_bit() {
    if !is_x86_feature_detected_avx2() {
        eprintln!("this processor has no AVX2: both runs take the baseline loops");
    }
    for nodes in [12, 47, 300] {
        let wide = run(true, nodes);
        let base = run(false, nodes);
        closed_loop::wide::set_enabled(true);
        assert!(
            wide.stats.switch_steps > 0,
            "the run crosses clamp switches"
        );
        assert_eq!(wide.stats, base.stats);
        assert_eq!(
            wide.i_x.to_bits(),
            base.i_x.to_bits(),
            "{} {}",
            wide.i_x,
            base.i_x
        );
        assert_eq!(bits(&wide.observer_error), bits(&base.observer_error));
        assert_eq!(wide.plant.len(), base.plant.len());
        for (a, b) in wide.plant.iter().zip(&base.plant) {
            assert_eq!(bits(a), bits(b));
        }
    }
}
