//! Scaling harness: `scaling cover [--max N]`.
//!
//! Times the whole cover pipeline (best of several runs) for growing N and
//! fits the growth exponent `t ~ N^k` by least squares on a log-log scale.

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

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let max = args
        .iter()
        .position(|a| a == "--max")
        .and_then(|k| args.get(k + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(100_000);
    match args.first().map(String::as_str) {
        Some("cover") | None => cover(max),
        Some(other) => {
            eprintln!("error: unknown harness '{other}' (known: cover)");
            std::process::exit(2);
        }
    }
}
