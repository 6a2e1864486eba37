//! The paper's example at one theta: timing and the headline numbers.
use closed_loop::integrate::Bdf;
use closed_loop::scenario::{example, CoverKind};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let nodes: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(47);
    let theta: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(15.0);
    let sc = example(nodes, 0.85, CoverKind::Paper, 1).unwrap();
    let t = std::time::Instant::now();
    let r = sc.run(theta, &Bdf::default(), 201).unwrap();
    let el = t.elapsed();
    println!(
        "N={nodes} theta={theta} dim={} status={:?} I_xr={:.6} I_xc={:.6} gap={:.3e} err_final={:.3e} time={:.1} ms",
        r.dim,
        r.distributed.status,
        r.distributed.i_x,
        r.centralized.i_x,
        r.gap(),
        r.distributed.observer_error.last().unwrap(),
        el.as_secs_f64() * 1e3
    );
    println!("stats {:?}", r.distributed.stats);
}
