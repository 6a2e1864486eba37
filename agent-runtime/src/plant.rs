//! The plant (MODEL.md §9): `x' = A x + B u` with `u` held between
//! samples, its outputs `y_i = C_i x_i` and the performance index
//! `I_x = integral ||x||^2 dt`.
//!
//! Between samples the plant is linear with a constant input, so it is
//! advanced by the Taylor series of its exact solution,
//!
//! ```text
//! x(t_k + s) = x + sum_{q >= 1} s^q / q! A^{q-1} (A x + b),   b = B u,
//! ```
//!
//! summed until the terms are below the rounding of `x` (so to rounding,
//! tighter than the tolerance of `cbdo simulate`), on substeps of length
//! `tau` with `tau ||A||_inf <= 1`. One series gives `x` at the substep's
//! end and at its five Gauss-Legendre points, where `||x||^2` is
//! integrated (order 10 in `tau`). Every product is a sparse one with `A`.

use closed_loop::assembly::{centralized_matrix, Csr};
use closed_loop::design_file::Design;
use faer::Mat;

/// The continuous plant of a design.
#[derive(Debug, Clone)]
pub struct Plant {
    n: usize,
    m: usize,
    a: Csr,
    a_norm: f64,
    b: Vec<Mat<f64>>,
    c: Vec<Mat<f64>>,
    x: Vec<f64>,
    u: Vec<f64>,
    i_x: f64,
    scratch: [Vec<f64>; 4],
}

/// Gauss-Legendre points and weights on `[0, 1]`, five points (order 10).
///
/// `||x||^2` carries twice the plant's fastest rate, so with
/// `tau ||A||_inf` up to 1 three points (order 6) left a relative error of
/// 1.7e-7 in `I_x` on the 12-node fixture at h = 10 ms (against the exact
/// Van Loan integral of `agent-runtime/tests/fixtures`); five points leave
/// rounding.
const GL: [(f64, f64); 5] = [
    (0.5 - 0.453_089_922_969_332_2, 0.118_463_442_528_094_54),
    (0.5 - 0.269_234_655_052_841_6, 0.239_314_335_249_683_23),
    (0.5, 0.284_444_444_444_444_45),
    (0.5 + 0.269_234_655_052_841_6, 0.239_314_335_249_683_23),
    (0.5 + 0.453_089_922_969_332_2, 0.118_463_442_528_094_54),
];

impl Plant {
    /// The plant of `design` at `x0`, with `u = 0` until set.
    pub fn new(design: &Design) -> Self {
        let sys = &design.sys;
        let n = sys.n();
        let dim = n * sys.nodes();
        // the plant alone: the centralized loop without its gains
        let a = centralized_matrix(sys, &[]);
        let a_norm = (0..dim)
            .map(|r| a.row(r).1.iter().map(|v| v.abs()).sum::<f64>())
            .fold(0.0, f64::max);
        Plant {
            n,
            m: sys.m(),
            a,
            a_norm,
            b: sys.b_all().to_vec(),
            c: sys.c_all().to_vec(),
            x: design.x0.clone(),
            u: vec![0.0; sys.m() * sys.nodes()],
            i_x: 0.0,
            scratch: std::array::from_fn(|_| vec![0.0; dim]),
        }
    }

    /// The state, node-major.
    pub fn state(&self) -> &[f64] {
        &self.x
    }

    /// `I_x` so far.
    pub fn performance_index(&self) -> f64 {
        self.i_x
    }

    /// `y_i = C_i x_i`.
    pub fn output(&self, i: usize) -> Vec<f64> {
        node_output(&self.c[i], &self.x[i * self.n..(i + 1) * self.n])
    }

    /// Holds `u_i` from now on.
    pub fn set_input(&mut self, i: usize, u: &[f64]) {
        self.u[i * self.m..(i + 1) * self.m].copy_from_slice(u);
    }

    /// The held input of node `i`.
    pub fn input(&self, i: usize) -> &[f64] {
        &self.u[i * self.m..(i + 1) * self.m]
    }

    /// Advances the plant by `h` with the held input, adding to `I_x`.
    pub fn advance(&mut self, h: f64) {
        let subs = (h * self.a_norm).ceil().max(1.0);
        let tau = h / subs;
        let mut b = std::mem::take(&mut self.scratch[0]);
        for i in 0..self.b.len() {
            let bi = &self.b[i];
            for r in 0..self.n {
                b[i * self.n + r] = (0..self.m)
                    .map(|k| bi[(r, k)] * self.u[i * self.m + k])
                    .sum();
            }
        }
        for _ in 0..subs as usize {
            self.substep(tau, &b);
        }
        self.scratch[0] = b;
    }

    /// One substep of the Taylor series (see the module documentation):
    /// `x` at the substep's end and at the Gauss-Legendre points from the
    /// same terms `tau^q / q! A^{q-1} (A x + b)`.
    fn substep(&mut self, tau: f64, b: &[f64]) {
        let [_, term, next, ends] = &mut self.scratch;
        let dim = self.x.len();
        // term_1 = tau (A x + b)
        self.a.apply(&self.x, term, false);
        for (t, bv) in term.iter_mut().zip(b) {
            *t = tau * (*t + bv);
        }
        ends.copy_from_slice(&self.x);
        let mut gl: [Vec<f64>; 5] = std::array::from_fn(|_| self.x.clone());
        let inf = |v: &[f64]| v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        let scale = inf(&self.x) + inf(term);
        let mut power = GL.map(|(c, _)| c);
        let mut previous = f64::INFINITY;
        for q in 1..=MAX_TERMS {
            let size = inf(term);
            for k in 0..dim {
                ends[k] += term[k];
            }
            for (g, (pw, pt)) in gl.iter_mut().zip(power.iter_mut().zip(GL)) {
                for k in 0..dim {
                    g[k] += *pw * term[k];
                }
                *pw *= pt.0;
            }
            if size == 0.0 || size + previous <= 0.5 * f64::EPSILON * scale {
                break;
            }
            previous = size;
            self.a.apply(term, next, false);
            let f = tau / (q + 1) as f64;
            for (t, v) in term.iter_mut().zip(next.iter()) {
                *t = f * v;
            }
        }
        let sq = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>();
        self.i_x += tau * gl.iter().zip(GL).map(|(g, (_, w))| w * sq(g)).sum::<f64>();
        std::mem::swap(&mut self.x, ends);
        ends.resize(dim, 0.0);
    }
}

/// The most Taylor terms of one substep (`tau ||A|| <= 1`: the terms fall
/// below rounding after about 20).
const MAX_TERMS: usize = 60;

/// `y_i = C_i x_i` (the one product every process uses, so the bits agree).
pub fn node_output(c: &Mat<f64>, xi: &[f64]) -> Vec<f64> {
    (0..c.nrows())
        .map(|r| (0..xi.len()).map(|k| c[(r, k)] * xi[k]).sum())
        .collect()
}
