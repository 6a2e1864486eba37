//! Seeded test matrices shared by the integration tests.
#![allow(dead_code, missing_docs)]

use faer::Mat;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

pub fn random(n: usize, m: usize, r: &mut ChaCha8Rng) -> Mat<f64> {
    Mat::from_fn(n, m, |_, _| r.random_range(-1.0..1.0))
}

/// A random matrix shifted to spectral abscissa about `-margin`.
pub fn stable(n: usize, margin: f64, r: &mut ChaCha8Rng) -> Mat<f64> {
    let mut a = random(n, n, r);
    let shift = observer_design::spectral_abscissa(a.as_ref()) + margin;
    for i in 0..n {
        a[(i, i)] -= shift;
    }
    a
}

/// A random symmetric positive semi-definite matrix `M M^T`.
pub fn spd(n: usize, r: &mut ChaCha8Rng) -> Mat<f64> {
    let m = random(n, n, r);
    &m * m.transpose() + Mat::<f64>::identity(n, n) * 1e-3
}

/// Backward error of a Lyapunov solution.
pub fn lyap_backward(a: &Mat<f64>, q: &Mat<f64>, x: &Mat<f64>) -> f64 {
    let r = a.transpose() * x + x * a + q;
    r.norm_l2() / (2.0 * a.norm_l2() * x.norm_l2() + q.norm_l2())
}
