//! The error type of this crate.

/// Why a design or a solve could not be done.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DesignError {
    /// Matrix shapes do not fit.
    #[error("{what}: expected {expected}, got {got}")]
    Shape {
        /// Which argument.
        what: &'static str,
        /// The shape needed.
        expected: String,
        /// The shape given.
        got: String,
    },
    /// An input holds NaN or an infinity.
    #[error("{what} has a non-finite entry")]
    NonFinite {
        /// Which argument.
        what: &'static str,
    },
    /// The Sylvester/Lyapunov operator is singular: two eigenvalues satisfy
    /// `lambda_i + lambda_j = 0` (Lyapunov) or `lambda_i(A) = -lambda_j(B)`.
    #[error("the equation has no unique solution: eigenvalues {lambda_a} and {lambda_b} sum to (nearly) zero")]
    SingularOperator {
        /// An eigenvalue of the first matrix (as text: may be complex).
        lambda_a: String,
        /// The eigenvalue of the second matrix it cancels.
        lambda_b: String,
    },
    /// The Riccati equation has no stabilizing solution.
    #[error("no stabilizing Riccati solution: {reason}")]
    NoStabilizingSolution {
        /// What failed.
        reason: String,
    },
    /// An iteration did not converge.
    #[error(
        "{method} did not converge in {iterations} iterations (last change {last_change:.3e})"
    )]
    NotConverged {
        /// The method.
        method: &'static str,
        /// Iterations done.
        iterations: usize,
        /// The last relative change.
        last_change: f64,
    },
    /// The real Schur decomposition failed.
    #[error("the real Schur decomposition did not converge")]
    SchurFailed,
    /// The pair is not controllable (or, by duality, not observable).
    #[error("the pair is not {property}: the mode at {mode} fails the PBH test (relative rank margin {margin:.2e})")]
    Uncontrollable {
        /// "controllable" or "observable".
        property: &'static str,
        /// The failing eigenvalue, as text.
        mode: String,
        /// The smallest singular value of the PBH matrix relative to its norm.
        margin: f64,
    },
    /// A node's observer error matrix `Lam_i(theta)` is not Hurwitz.
    #[error("node {node}: Lam_i(theta) is not Hurwitz at theta = {theta} (spectral abscissa {abscissa:.3e})")]
    NotHurwitz {
        /// The node.
        node: usize,
        /// The gain.
        theta: f64,
        /// The largest real part of its eigenvalues.
        abscissa: f64,
    },
    /// A node's `(C_i, A_ii)` is not observable.
    #[error("node {node}: (C_i, A_ii) is not observable")]
    Unobservable {
        /// The node.
        node: usize,
    },
    /// Bad parameters.
    #[error("{0}")]
    InvalidParameter(String),
}

/// Checks a matrix for non-finite entries.
pub(crate) fn check_finite(
    what: &'static str,
    m: faer::MatRef<'_, f64>,
) -> Result<(), DesignError> {
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            if !m[(i, j)].is_finite() {
                return Err(DesignError::NonFinite { what });
            }
        }
    }
    Ok(())
}

/// Checks a shape.
pub(crate) fn check_shape(
    what: &'static str,
    m: faer::MatRef<'_, f64>,
    rows: usize,
    cols: usize,
) -> Result<(), DesignError> {
    if m.nrows() != rows || m.ncols() != cols {
        return Err(DesignError::Shape {
            what,
            expected: format!("{rows}x{cols}"),
            got: format!("{}x{}", m.nrows(), m.ncols()),
        });
    }
    Ok(())
}

/// Checks that a matrix is square.
pub(crate) fn check_square(
    what: &'static str,
    m: faer::MatRef<'_, f64>,
) -> Result<usize, DesignError> {
    check_shape(what, m, m.nrows(), m.nrows())?;
    Ok(m.nrows())
}
