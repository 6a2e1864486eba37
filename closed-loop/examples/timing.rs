//! Where the time of one run goes.
use closed_loop::assembly::centralized_matrix;
use closed_loop::integrate::Bdf;
use closed_loop::scenario::{example, CoverKind};
use closed_loop::simulate::{simulate_linear, simulate_loop, SimulationSettings};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let nodes: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(47);
    let theta: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(15.0);
    let rtol: f64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1e-8);
    let sc = example(nodes, 0.85, CoverKind::Paper, 1).unwrap();
    let t = std::time::Instant::now();
    let cl = sc.assemble(theta, None).unwrap();
    let t_as = t.elapsed();
    let z0 = cl.initial_state(&sc.x0, &sc.xhat0);
    let s = SimulationSettings::default();
    let atol: f64 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(rtol * 1e-2);
    let bdf = Bdf { rtol, atol, ..Default::default() };
    let t = std::time::Instant::now();
    let r = simulate_loop(&cl, &z0, &s, &bdf).unwrap();
    let t_sim = t.elapsed();
    let t = std::time::Instant::now();
    let c = simulate_linear(centralized_matrix(&sc.sys, &sc.k), 2, &sc.x0, &s, &bdf).unwrap();
    let t_c = t.elapsed();
    println!("dim {} nnz(M) {} nsat {} | assemble {:.1} ms, loop {:.1} ms, central {:.1} ms", cl.dim(), cl.m.nnz(), cl.f.nrows(),
        t_as.as_secs_f64()*1e3, t_sim.as_secs_f64()*1e3, t_c.as_secs_f64()*1e3);
    println!("I_xr {:.10} I_xc {:.10} stats {:?}", r.i_x, c.i_x, r.stats);
}
