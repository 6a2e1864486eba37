//! The exact zero-order-hold discretization of an agent (MODEL.md §9):
//!
//! ```text
//! Phi = exp(F h),   Psi = integral_0^h exp(F s) ds,
//! exp([[F h, I h], [0, 0]]) = [[Phi, Psi], [0, I]]
//! ```
//!
//! one matrix exponential of the augmented `2d x 2d` matrix, by
//! nalgebra's scaling and squaring with Padé approximants (Al-Mohy and
//! Higham 2009, the algorithm of scipy's `expm`; deterministic: no
//! randomized norm estimate, so every process gets the same bits).

use faer::Mat;
use nalgebra::DMatrix;

/// `[Phi | Psi]` of `F` at period `h`, row-major `d x 2d`: the update
/// `z+ = Phi z + Psi r` is one product with `[z; r]`.
pub fn zoh(f: &Mat<f64>, h: f64) -> Vec<f64> {
    let d = f.nrows();
    let mut aug = DMatrix::<f64>::zeros(2 * d, 2 * d);
    for r in 0..d {
        for c in 0..d {
            aug[(r, c)] = f[(r, c)] * h;
        }
        aug[(r, d + r)] = h;
    }
    let e = aug.exp();
    let mut out = Vec::with_capacity(2 * d * d);
    for r in 0..d {
        for c in 0..2 * d {
            out.push(e[(r, c)]);
        }
    }
    out
}

/// `[Phi' | Psi']` of the sampled-data redesign (MODEL.md §9a). With
/// `F = F_0 + U + C` (the model, the control estimates, the corrections'
/// own-state terms), one period is a correction step, then a prediction:
///
/// ```text
/// z_c = exp(C h) z + Psi_C r,            Psi_C = integral_0^h exp(C s) ds,
/// z+  = (exp(F_0 h) + Psi_0 U) z_c,      Psi_0 = integral_0^h exp(F_0 s) ds,
/// ```
///
/// with `r = G w + H y` the neighbours' and the sensor's terms. The
/// correction step is the corrections' own flow over the period (output
/// injection and consensus relaxing towards the held values); its fixed
/// points are the estimates whose innovations are zero. The prediction is
/// the model's exact flow with the control estimates held as the plant
/// holds its input. So `Phi' = M exp(C h)`, `Psi' = M Psi_C`,
/// `M = exp(F_0 h) + Psi_0 U`.
pub fn redesign(f: &Mat<f64>, f_input: &Mat<f64>, f_correction: &Mat<f64>, h: f64) -> Vec<f64> {
    let d = f.nrows();
    let f0 = f - f_input - f_correction;
    let model = zoh(&f0, h);
    let corr = zoh(f_correction, h);
    let at = |m: &[f64], r: usize, c: usize| m[r * 2 * d + c];
    // M = exp(F_0 h) + Psi_0 U
    let mut mm = Mat::<f64>::zeros(d, d);
    for r in 0..d {
        for c in 0..d {
            let mut v = at(&model, r, c);
            for k in 0..d {
                v += at(&model, r, d + k) * f_input[(k, c)];
            }
            mm[(r, c)] = v;
        }
    }
    let mut out = vec![0.0; 2 * d * d];
    for r in 0..d {
        for c in 0..2 * d {
            out[r * 2 * d + c] = (0..d).map(|k| mm[(r, k)] * at(&corr, k, c)).sum();
        }
    }
    out
}

/// `out = [Phi | Psi] [z; r]` for the row-major `d x 2d` matrix `pp`.
pub fn apply(pp: &[f64], z: &[f64], r: &[f64], out: &mut [f64]) {
    let d = z.len();
    for (row, o) in pp.chunks_exact(2 * d).zip(out.iter_mut()) {
        let (phi, psi) = row.split_at(d);
        *o = dot(phi, z) + dot(psi, r);
    }
}

/// A dot product in eight fixed lanes (position `k` into lane `k mod 8`,
/// the lanes added pairwise at the end): the compiler keeps the lanes in
/// vector registers, and the order of the additions, so the bits, is the
/// same on every machine and in every process.
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    for (l, (x, y)) in ra.iter().zip(rb).enumerate() {
        acc[l] += x * y;
    }
    ((acc[0] + acc[4]) + (acc[2] + acc[6])) + ((acc[1] + acc[5]) + (acc[3] + acc[7]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `[Phi | Psi]` against a fine RK4 integration of `z' = F z + r` with
    /// `r` held, from `z = e_k` (`r = 0`, Phi's columns) and from `z = 0`
    /// (`r = e_k`, Psi's columns), on a stiff, non-normal `F`.
    #[test]
    fn phi_and_psi_match_an_integrated_reference() {
        let d = 4;
        let f = Mat::from_fn(d, d, |r, c| {
            if r == c {
                -(1.0 + 30.0 * r as f64)
            } else if c == r + 1 {
                5.0
            } else if r == c + 2 {
                -2.0
            } else {
                0.0
            }
        });
        let h = 0.05;
        let pp = zoh(&f, h);
        let rk4 = |z0: &[f64], r: &[f64]| {
            let rhs = |z: &[f64]| -> Vec<f64> {
                (0..d)
                    .map(|i| (0..d).map(|j| f[(i, j)] * z[j]).sum::<f64>() + r[i])
                    .collect()
            };
            let steps = 20_000;
            let dt = h / steps as f64;
            let mut z = z0.to_vec();
            for _ in 0..steps {
                let k1 = rhs(&z);
                let z2: Vec<f64> = (0..d).map(|i| z[i] + 0.5 * dt * k1[i]).collect();
                let k2 = rhs(&z2);
                let z3: Vec<f64> = (0..d).map(|i| z[i] + 0.5 * dt * k2[i]).collect();
                let k3 = rhs(&z3);
                let z4: Vec<f64> = (0..d).map(|i| z[i] + dt * k3[i]).collect();
                let k4 = rhs(&z4);
                for i in 0..d {
                    z[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
                }
            }
            z
        };
        for k in 0..d {
            let e: Vec<f64> = (0..d).map(|i| f64::from(u8::from(i == k))).collect();
            let zero = vec![0.0; d];
            let mut out = vec![0.0; d];
            apply(&pp, &e, &zero, &mut out);
            let want = rk4(&e, &zero);
            for i in 0..d {
                assert!((out[i] - want[i]).abs() < 1e-12, "Phi[{i},{k}]");
            }
            apply(&pp, &zero, &e, &mut out);
            let want = rk4(&zero, &e);
            for i in 0..d {
                assert!((out[i] - want[i]).abs() < 1e-13, "Psi[{i},{k}]");
            }
        }
    }
}
