//! The control toolbox and the per-node high-gain design, in a few lines.
//!
//! `cargo run -p observer-design --example toolbox`

use faer::mat;

fn main() -> Result<(), observer_design::DesignError> {
    // the double integrator: LQR, pole placement, a Lyapunov equation
    let a = mat![[0.0, 1.0], [0.0, 0.0]];
    let b = mat![[0.0], [1.0]];
    let q = mat![[1.0, 0.0], [0.0, 1.0]];
    let r = mat![[1.0]];
    let lqr = observer_design::lqr(a.as_ref(), b.as_ref(), q.as_ref(), r.as_ref())?;
    println!(
        "lqr: K = [{:.6}, {:.6}], residual {:.1e}",
        lqr.k[(0, 0)],
        lqr.k[(0, 1)],
        lqr.residual
    );
    let k = observer_design::place(a.as_ref(), b.as_ref(), &[(-1.0, 1.0), (-1.0, -1.0)])?;
    println!("place at -1 ± i: K = [{:.3}, {:.3}]", k[(0, 0)], k[(0, 1)]);
    let cl = &a - &b * &lqr.k;
    let x = observer_design::lyap(cl.as_ref(), q.as_ref())?;
    println!(
        "lyap of A - BK: X = [[{:.4}, {:.4}], [{:.4}, {:.4}]]",
        x[(0, 0)],
        x[(0, 1)],
        x[(1, 0)],
        x[(1, 1)]
    );
    // one node of the paper's example (MODEL.md §7) at theta = 15
    let a_ii = mat![[0.0, 1.0], [-2.0, -66.0]];
    let c_i = mat![[1.0, 0.0]];
    let o = observer_design::obsv(a_ii.as_ref(), c_i.as_ref())?;
    println!(
        "obsv(A_ii, C_i) has rank 2: det = {:.1}",
        o[(0, 0)] * o[(1, 1)] - o[(0, 1)] * o[(1, 0)]
    );
    Ok(())
}
