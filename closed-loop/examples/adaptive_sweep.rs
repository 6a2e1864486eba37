//! The theta sweep of the paper's example with the adaptive coupling of
//! MODEL.md §4a beside the fixed `g = gamma theta^(n-1)`, `gamma = 100
//! theta^2`, as a Markdown table.
//!
//! `cargo run --release -p closed-loop --example adaptive_sweep [PHYSICAL COMM [KAPPA...]]`
//! (default: the demo's 47-node networks of the test fixtures, kappa 1 and
//! 100, from g0 = 0).
use closed_loop::adaptive::AdaptiveCoupling;
use closed_loop::integrate::Bdf;
use closed_loop::scenario::{example_on, run_design, CoverKind};
use cover_graph::{network_pair, EdgeList, NamedList, NetworkPair};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let fixtures = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/scipy");
    let (phys, comm) = match args.as_slice() {
        [p, c, ..] => (p.clone(), c.clone()),
        _ => (
            format!("{fixtures}/demo47.csv"),
            format!("{fixtures}/demo47.comm.csv"),
        ),
    };
    let kappas: Vec<f64> = if args.len() > 2 {
        args[2..]
            .iter()
            .map(|k| k.parse())
            .collect::<Result<_, _>>()?
    } else {
        vec![1.0, 100.0]
    };
    let (pl, cl) = (EdgeList::read(&phys)?, EdgeList::read(&comm)?);
    let named = |list, origin| NamedList { list, origin };
    let NetworkPair { physical, comm, .. } =
        network_pair(named(&pl, &phys), named(&cl, &comm), None, false)?;
    let sc = example_on(physical, comm, CoverKind::Paper, 1)?;
    println!("| theta | coupling | I_xr - I_xc | observer error at 10 s | final gains max / mean | fixed g | gamma_min |");
    println!("|---|---|---|---|---|---|---|");
    let bdf = Bdf::default();
    for theta in [2.0, 3.0, 5.0, 7.0, 9.0, 12.0, 15.0] {
        let (mut design, extra) = sc.design_file(theta, None)?;
        let gamma_min = extra
            .iter()
            .find(|(k, _)| *k == "gamma_min")
            .and_then(|(_, v)| v.as_f64())
            .map_or("none (D <= 0)".to_string(), |g| format!("{g:.3e}"));
        let row = |label: String, design: &closed_loop::design_file::Design| {
            let r = run_design(design, &bdf, 201)?;
            let g = &r.distributed.adaptive_gains;
            let gains = if g.is_empty() {
                "—".to_string()
            } else {
                let max = g.iter().copied().fold(0.0, f64::max);
                format!("{max:.3e} / {:.3e}", g.iter().sum::<f64>() / g.len() as f64)
            };
            println!(
                "| {theta} | {label} | {:.4e} | {:.2e} | {gains} | {:.3e} | {gamma_min} |",
                r.gap(),
                r.distributed
                    .observer_error
                    .last()
                    .copied()
                    .unwrap_or(f64::NAN),
                design.coupling
            );
            Ok::<(), Box<dyn std::error::Error>>(())
        };
        row("fixed".into(), &design)?;
        for &kappa in &kappas {
            design.adaptive = Some(AdaptiveCoupling { kappa, g0: 0.0 });
            row(format!("adaptive, kappa = {kappa}"), &design)?;
        }
    }
    Ok(())
}
