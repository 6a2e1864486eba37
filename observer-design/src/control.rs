//! Controller gains (MODEL.md §5, §7), in the model's convention
//! `u_i = sum_j K_ij x_j` (closed loop `A + B K`).

use faer::Mat;
use rayon::prelude::*;

use crate::place::place_single_input;
use crate::riccati::lqr_engine as lqr;
use crate::system::{Block, BlockSystem, MicrogridParameters};
use crate::{solve_lyapunov, spectral_abscissa, DesignError, LyapunovMethod};

/// The example's decoupling design (MODEL.md §7): `K_ij = -[c_i b_ij V_i
/// V_j, 0]` for `j ∈ N_i` (cancels the coupling, so `A + B K` is block
/// diagonal) and `K_ii` placing the poles of `A_ii + B_i K_ii` at `poles`
/// (default `(-1, -1/tau_i)`, which keeps the plant's own damping:
/// `K_ii ≈ -[1/tau_i, 1]`).
///
/// # Errors
/// From [`place_single_input`] (uncontrollable node), or mismatched parameters.
pub fn decoupling_gains(
    sys: &BlockSystem,
    par: &MicrogridParameters,
    poles: Option<(f64, f64)>,
) -> Result<Vec<Block>, DesignError> {
    if sys.n() != 2 || sys.m() != 1 || par.tau.len() != sys.nodes() {
        return Err(DesignError::InvalidParameter(
            "the decoupling design is for the microgrid example (n = 2, m = 1)".into(),
        ));
    }
    let mut out = Vec::new();
    for i in 0..sys.nodes() {
        for blk in sys.a_row(i) {
            if blk.j != i {
                // B_i K_ij = -A_ij with B_i = [0; 1]: K_ij = -(row 1 of A_ij)
                out.push(Block {
                    i,
                    j: blk.j,
                    value: faer::mat![[-blk.value[(1, 0)], -blk.value[(1, 1)]]],
                });
            }
        }
        let (p1, p2) = poles.unwrap_or((-1.0, -1.0 / par.tau[i]));
        let (k, _) = place_single_input(
            sys.a_ii(i).as_ref(),
            sys.b(i).as_ref(),
            &[(p1, 0.0), (p2, 0.0)],
        )?;
        out.push(Block { i, j: i, value: -k });
    }
    out.sort_by_key(|b| (b.i, b.j));
    Ok(out)
}

/// The dense `mN x nN` matrix of a block gain list.
pub fn dense_gain(sys: &BlockSystem, k: &[Block]) -> Mat<f64> {
    let (n, m, nodes) = (sys.n(), sys.m(), sys.nodes());
    let mut out = Mat::zeros(m * nodes, n * nodes);
    for b in k {
        for r in 0..m {
            for c in 0..n {
                out[(b.i * m + r, b.j * n + c)] = b.value[(r, c)];
            }
        }
    }
    out
}

/// What truncating the centralized LQR to the physical neighbourhoods does.
#[derive(Debug, Clone, PartialEq)]
pub struct TruncationReport {
    /// Spectral abscissa of `A + B K` with the full LQR gain.
    pub full_abscissa: f64,
    /// Spectral abscissa with the truncated gain (must be negative).
    pub truncated_abscissa: f64,
    /// LQR cost `tr(X)` (expected cost for `E[x0 x0^T] = I`).
    pub full_cost: f64,
    /// The truncated gain's cost `tr(P)`,
    /// `(A + B K_t)^T P + P (A + B K_t) + Q + K_t^T R K_t = 0`.
    pub truncated_cost: f64,
    /// `100 (truncated_cost - full_cost) / full_cost`.
    pub cost_increase_pct: f64,
    /// Largest dropped entry relative to the largest kept one.
    pub dropped_ratio: f64,
}

/// Centralized LQR with `Q = q I`, `R = r I`, truncated to
/// `K_ij, j ∈ N_i ∪ {i}`, with the closed loop checked Hurwitz and the
/// truncation's cost reported. Dense `nN x nN`: for systems up to a few
/// thousand states.
///
/// # Errors
/// From the Riccati solver; [`DesignError::NotHurwitz`] (node = `usize::MAX`)
/// when the truncated closed loop is not stable.
pub fn truncated_lqr(
    sys: &BlockSystem,
    q: f64,
    r: f64,
) -> Result<(Vec<Block>, TruncationReport), DesignError> {
    let (n, m, nodes) = (sys.n(), sys.m(), sys.nodes());
    let a = sys.dense_a();
    let b = sys.dense_b();
    let qm = Mat::<f64>::identity(n * nodes, n * nodes) * q;
    let rm = Mat::<f64>::identity(m * nodes, m * nodes) * r;
    let (kf, x, _) = lqr(a.as_ref(), b.as_ref(), qm.as_ref(), rm.as_ref())?;
    let phys = sys.physical_network();
    let mut blocks = Vec::new();
    let mut kt = Mat::<f64>::zeros(m * nodes, n * nodes);
    let (mut kept, mut dropped) = (0.0f64, 0.0f64);
    for i in 0..nodes {
        let mut cols: Vec<usize> = phys.neighbors(i).iter().map(|&j| j as usize).collect();
        cols.push(i);
        cols.sort_unstable();
        for j in 0..nodes {
            let keep = cols.binary_search(&j).is_ok();
            let mut v = Mat::<f64>::zeros(m, n);
            for rr in 0..m {
                for cc in 0..n {
                    let e = -kf[(i * m + rr, j * n + cc)];
                    v[(rr, cc)] = e;
                    if keep {
                        kt[(i * m + rr, j * n + cc)] = e;
                        kept = kept.max(e.abs());
                    } else {
                        dropped = dropped.max(e.abs());
                    }
                }
            }
            if keep {
                blocks.push(Block { i, j, value: v });
            }
        }
    }
    let acl_f = &a - &b * &kf;
    let acl_t = &a + &b * &kt;
    let truncated_abscissa = spectral_abscissa(acl_t.as_ref());
    if truncated_abscissa.is_nan() || truncated_abscissa >= 0.0 {
        return Err(DesignError::NotHurwitz {
            node: usize::MAX,
            theta: f64::NAN,
            abscissa: truncated_abscissa,
        });
    }
    let rhs = &qm + kt.transpose() * &rm * &kt;
    let (p, _) = solve_lyapunov(acl_t.as_ref(), rhs.as_ref(), LyapunovMethod::Auto)?;
    let trace = |mm: &Mat<f64>| (0..mm.nrows()).map(|i| mm[(i, i)]).sum::<f64>();
    let (fc, tc) = (trace(&x), trace(&p));
    Ok((
        blocks,
        TruncationReport {
            full_abscissa: spectral_abscissa(acl_f.as_ref()),
            truncated_abscissa,
            full_cost: fc,
            truncated_cost: tc,
            cost_increase_pct: 100.0 * (tc - fc) / fc,
            dropped_ratio: if kept > 0.0 { dropped / kept } else { 0.0 },
        },
    ))
}

/// Localized LQR: for each node `i`, the LQR of the subsystem on `i`'s
/// `hops`-hop neighbourhood in the (undirected) physical network, keeping
/// node `i`'s rows restricted to `N_i ∪ {i}`. `N` small Riccati problems,
/// solved in parallel.
///
/// # Errors
/// The first node whose local Riccati problem fails.
pub fn localized_lqr(
    sys: &BlockSystem,
    hops: usize,
    q: f64,
    r: f64,
) -> Result<Vec<Block>, DesignError> {
    let (n, m, nodes) = (sys.n(), sys.m(), sys.nodes());
    let phys = sys.physical_network();
    // undirected adjacency for the neighbourhoods
    let mut und: Vec<Vec<u32>> = vec![Vec::new(); nodes];
    for i in 0..nodes {
        for &j in phys.neighbors(i) {
            und[i].push(j);
            und[j as usize].push(i as u32);
        }
    }
    for l in &mut und {
        l.sort_unstable();
        l.dedup();
    }
    let per_node: Result<Vec<Vec<Block>>, DesignError> = (0..nodes)
        .into_par_iter()
        .map(|i| {
            let mut ball = vec![i as u32];
            let mut frontier = vec![i as u32];
            for _ in 0..hops {
                let mut next = Vec::new();
                for &u in &frontier {
                    for &v in &und[u as usize] {
                        if !ball.contains(&v) && !next.contains(&v) {
                            next.push(v);
                        }
                    }
                }
                ball.extend_from_slice(&next);
                frontier = next;
            }
            ball.sort_unstable();
            let s = ball.len();
            let pos = |j: usize| ball.binary_search(&(j as u32)).ok();
            let mut a = Mat::<f64>::zeros(n * s, n * s);
            let mut b = Mat::<f64>::zeros(n * s, m * s);
            for (bi, &node) in ball.iter().enumerate() {
                for blk in sys.a_row(node as usize) {
                    if let Some(bj) = pos(blk.j) {
                        for rr in 0..n {
                            for cc in 0..n {
                                a[(bi * n + rr, bj * n + cc)] = blk.value[(rr, cc)];
                            }
                        }
                    }
                }
                let bb = sys.b(node as usize);
                for rr in 0..n {
                    for cc in 0..m {
                        b[(bi * n + rr, bi * m + cc)] = bb[(rr, cc)];
                    }
                }
            }
            let qm = Mat::<f64>::identity(n * s, n * s) * q;
            let rm = Mat::<f64>::identity(m * s, m * s) * r;
            let (k, _, _) = lqr(a.as_ref(), b.as_ref(), qm.as_ref(), rm.as_ref())?;
            let me = pos(i).expect("i is in its ball");
            let mut cols: Vec<usize> = phys.neighbors(i).iter().map(|&j| j as usize).collect();
            cols.push(i);
            cols.sort_unstable();
            Ok(cols
                .into_iter()
                .map(|j| {
                    let bj = pos(j).expect("neighbours are within one hop");
                    Block {
                        i,
                        j,
                        value: Mat::from_fn(m, n, |rr, cc| -k[(me * m + rr, bj * n + cc)]),
                    }
                })
                .collect())
        })
        .collect();
    Ok(per_node?.into_iter().flatten().collect())
}
