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
    /// The Sylvester/Lyapunov/Stein operator is singular: two eigenvalues
    /// satisfy `lambda_i + lambda_j = 0` (Lyapunov), `lambda_i(A) =
    /// -lambda_j(B)` (Sylvester) or `lambda_i lambda_j = 1` (discrete
    /// Lyapunov).
    #[error(
        "the equation has no unique solution: eigenvalues {lambda_a} and {lambda_b} {relation}"
    )]
    SingularOperator {
        /// An eigenvalue of the first matrix (as text: may be complex).
        lambda_a: String,
        /// The eigenvalue of the second matrix it cancels.
        lambda_b: String,
        /// How they cancel: "sum to (nearly) zero", "have product (nearly) 1".
        relation: &'static str,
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
    /// A matrix that must be symmetric is not.
    #[error("{what} must be symmetric (largest asymmetry {asymmetry:.2e} relative to its norm)")]
    NotSymmetric {
        /// Which argument.
        what: &'static str,
        /// `max |M_ij - M_ji| / ||M||_F`.
        asymmetry: f64,
    },
    /// A matrix that must be positive definite is not.
    #[error("{what} must be symmetric positive definite")]
    NotPositiveDefinite {
        /// Which argument.
        what: &'static str,
    },
    /// A matrix that must be stable is not (Hurwitz in continuous time,
    /// Schur in discrete time).
    #[error("{what} is not {kind} (its eigenvalue {mode} is not inside the stability region)")]
    Unstable {
        /// Which matrix.
        what: &'static str,
        /// "Hurwitz" or "Schur stable".
        kind: &'static str,
        /// The offending eigenvalue, as text.
        mode: String,
    },
    /// A solver's answer failed its residual check and was not returned.
    #[error("{what}: the residual {residual:.2e} (relative to the data) exceeds {tolerance:.1e}; the answer is not returned")]
    Residual {
        /// The solver.
        what: &'static str,
        /// The relative residual reached.
        residual: f64,
        /// The tolerance it had to meet.
        tolerance: f64,
    },
    /// Pole placement did not achieve the requested poles.
    #[error("the achieved poles miss the requested ones by {max_error:.2e} (relative; tolerance {tolerance:.1e}); eigenvector condition number {condition:.2e}")]
    PolesMissed {
        /// The closed-loop eigenvalues the gain gives, `(re, im)`.
        achieved: Vec<(f64, f64)>,
        /// The largest distance from a requested pole to its achieved match,
        /// relative to the largest requested pole's modulus.
        max_error: f64,
        /// The tolerance it had to meet.
        tolerance: f64,
        /// The 2-norm condition number of the closed-loop eigenvector
        /// matrix (NaN when not computed).
        condition: f64,
    },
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
