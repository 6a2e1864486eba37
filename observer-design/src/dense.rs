//! Small dense helpers shared by the solvers.

use faer::{Mat, MatRef};

/// faer → nalgebra.
pub(crate) fn to_na(m: MatRef<'_, f64>) -> nalgebra::DMatrix<f64> {
    nalgebra::DMatrix::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}

/// nalgebra → faer.
pub(crate) fn from_na(m: &nalgebra::DMatrix<f64>) -> Mat<f64> {
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)])
}

/// Frobenius norm.
pub fn fro(m: MatRef<'_, f64>) -> f64 {
    m.norm_l2()
}

/// `(M + M^T) / 2`.
pub(crate) fn symmetrize(m: &mut Mat<f64>) {
    let n = m.nrows();
    for j in 0..n {
        for i in 0..j {
            let v = 0.5 * (m[(i, j)] + m[(j, i)]);
            m[(i, j)] = v;
            m[(j, i)] = v;
        }
    }
}

/// Eigenvalues of a real square matrix (as `(re, im)` pairs).
pub fn eigenvalues(a: MatRef<'_, f64>) -> Vec<(f64, f64)> {
    if a.nrows() == 0 {
        return Vec::new();
    }
    match a.eigenvalues() {
        Ok(v) => v.iter().map(|z| (z.re, z.im)).collect(),
        Err(_) => to_na(a)
            .complex_eigenvalues()
            .iter()
            .map(|z| (z.re, z.im))
            .collect(),
    }
}

/// The spectral abscissa `max Re(lambda)`; `-inf` for an empty matrix.
///
/// # Example
/// ```
/// let a = faer::mat![[0.0, 1.0], [-2.0, -3.0]];
/// assert!((observer_design::spectral_abscissa(a.as_ref()) + 1.0).abs() < 1e-12);
/// ```
pub fn spectral_abscissa(a: MatRef<'_, f64>) -> f64 {
    eigenvalues(a)
        .iter()
        .map(|z| z.0)
        .fold(f64::NEG_INFINITY, f64::max)
}

pub(crate) fn fmt_complex(re: f64, im: f64) -> String {
    if im.abs() < 1e-300 {
        format!("{re:.6e}")
    } else {
        format!("{re:.6e}{:+.6e}i", im)
    }
}

/// Order up to which [`lu_inverse`] factors sequentially: faer's parallel
/// LU and inverse were slower than the sequential ones at n = 200 and 500
/// on two cores (thread hand-offs dominate at these sizes).
const SEQUENTIAL_LU_UP_TO: usize = 600;

/// The inverse of a square `a` and the diagonal of its `U` factor (for
/// determinants and singularity tests), by LU with partial pivoting.
pub(crate) fn lu_inverse(a: MatRef<'_, f64>) -> (Mat<f64>, Vec<f64>) {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::lu::partial_pivoting::{factor, inverse};
    let n = a.nrows();
    let par = if n <= SEQUENTIAL_LU_UP_TO {
        faer::Par::Seq
    } else {
        faer::get_global_parallelism()
    };
    let mut lu = a.to_owned();
    let mut fwd = vec![0usize; n];
    let mut bwd = vec![0usize; n];
    let (_, perm) = factor::lu_in_place(
        lu.as_mut(),
        &mut fwd,
        &mut bwd,
        par,
        MemStack::new(&mut MemBuffer::new(
            factor::lu_in_place_scratch::<usize, f64>(n, n, par, Default::default()),
        )),
        Default::default(),
    );
    let mut l = Mat::<f64>::identity(n, n);
    let mut u = Mat::<f64>::zeros(n, n);
    for j in 0..n {
        for i in 0..n {
            if i > j {
                l[(i, j)] = lu[(i, j)];
            } else {
                u[(i, j)] = lu[(i, j)];
            }
        }
    }
    let diag: Vec<f64> = (0..n).map(|i| u[(i, i)]).collect();
    let mut out = Mat::<f64>::zeros(n, n);
    inverse::inverse(
        out.as_mut(),
        l.as_ref(),
        u.as_ref(),
        perm,
        par,
        MemStack::new(&mut MemBuffer::new(inverse::inverse_scratch::<usize, f64>(
            n, par,
        ))),
    );
    (out, diag)
}
