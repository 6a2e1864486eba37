"""The control toolbox against scipy (residuals and reference solutions)
and its errors."""

import numpy as np
import pytest
import scipy.linalg as sl

import cbdo


def rng_matrices(seed, n, m):
    r = np.random.default_rng(seed)
    a = r.standard_normal((n, n))
    # shift to Hurwitz, keep it non-normal
    a -= (np.max(np.linalg.eigvals(a).real) + 0.5) * np.eye(n)
    b = r.standard_normal((n, m))
    q = r.standard_normal((n, n))
    return a, b, q @ q.T + np.eye(n)


def rel(x, ref):
    return np.linalg.norm(x - ref) / np.linalg.norm(ref)


@pytest.mark.parametrize("n", [1, 2, 5, 12, 60])
def test_lyap_matches_scipy(n):
    a, _, q = rng_matrices(n, n, 1)
    x = cbdo.lyap(a, q)
    # scipy solves A X + X A^H = Q
    assert rel(x, sl.solve_continuous_lyapunov(a, -q)) < 1e-9
    assert np.linalg.norm(a @ x + x @ a.T + q) < 1e-9 * np.linalg.norm(q) * max(1, np.linalg.norm(a) * np.linalg.norm(x))


@pytest.mark.parametrize("n", [1, 3, 8, 30])
def test_dlyap_matches_scipy(n):
    a, _, q = rng_matrices(100 + n, n, 1)
    a = a / (1.1 * np.max(np.abs(np.linalg.eigvals(a))))
    x = cbdo.dlyap(a, q)
    assert rel(x, sl.solve_discrete_lyapunov(a, q)) < 1e-9


@pytest.mark.parametrize("n,m", [(2, 1), (4, 2), (10, 3)])
def test_care_and_lqr_match_scipy(n, m):
    a, b, q = rng_matrices(200 + n, n, m)
    a += 2.0 * np.eye(n)  # unstable, stabilizable
    r = np.eye(m) * 0.5
    x, poles, g = cbdo.care(a, b, q, r)
    ref = sl.solve_continuous_are(a, b, q, r)
    assert rel(x, ref) < 1e-8
    assert np.allclose(g, np.linalg.solve(r, b.T @ ref), rtol=1e-7, atol=1e-9)
    assert np.all(poles.real < 0)
    np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(np.linalg.eigvals(a - b @ g)), rtol=1e-7)
    k, s, e = cbdo.lqr(a, b, q, r)
    assert np.array_equal(k, g) and np.array_equal(s, x) and np.array_equal(e, poles)


@pytest.mark.parametrize("n,m", [(2, 1), (5, 2)])
def test_dare_and_dlqr_match_scipy(n, m):
    a, b, q = rng_matrices(300 + n, n, m)
    r = np.eye(m)
    x, poles, g = cbdo.dare(a, b, q, r)
    ref = sl.solve_discrete_are(a, b, q, r)
    assert rel(x, ref) < 1e-8
    assert np.allclose(g, np.linalg.solve(r + b.T @ ref @ b, b.T @ ref @ a), rtol=1e-7, atol=1e-9)
    assert np.all(np.abs(poles) < 1)
    k, s, e = cbdo.dlqr(a, b, q, r)
    assert np.array_equal(k, g)


def test_care_defaults_r_to_the_identity():
    a, b, q = rng_matrices(7, 3, 2)
    x, _, _ = cbdo.care(a, b, q)
    assert rel(x, sl.solve_continuous_are(a, b, q, np.eye(2))) < 1e-8


@pytest.mark.parametrize("m", [1, 2, 3])
def test_place_reaches_the_poles(m):
    a, b, _ = rng_matrices(400 + m, 5, m)
    p = np.array([-1.0, -2.0, -3.0 + 1.0j, -3.0 - 1.0j, -4.0])
    k = cbdo.place(a, b, p)
    got = np.sort_complex(np.linalg.eigvals(a - b @ k))
    np.testing.assert_allclose(got, np.sort_complex(p), rtol=1e-8, atol=1e-8)


def test_ctrb_and_obsv_are_the_stacked_products():
    a, b, _ = rng_matrices(5, 4, 2)
    c = b.T
    want_c = np.hstack([np.linalg.matrix_power(a, k) @ b for k in range(4)])
    want_o = np.vstack([c @ np.linalg.matrix_power(a, k) for k in range(4)])
    np.testing.assert_allclose(cbdo.ctrb(a, b), want_c, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(cbdo.obsv(a, c), want_o, rtol=1e-13, atol=1e-13)


def test_python_control_agrees_where_installed():
    control = pytest.importorskip("control")
    a, b, q = rng_matrices(9, 4, 2)
    k, s, e = cbdo.lqr(a, b, q, np.eye(2))
    kc, sc, _ = control.lqr(a, b, q, np.eye(2))
    assert rel(k, np.asarray(kc)) < 1e-8 and rel(s, np.asarray(sc)) < 1e-8


def test_bad_input_is_a_value_or_type_error():
    with pytest.raises(ValueError, match="A"):
        cbdo.lyap(np.ones((2, 3)), np.eye(2))
    with pytest.raises(ValueError, match="finite"):
        cbdo.lyap([[np.nan, 0.0], [0.0, -1.0]], np.eye(2))
    with pytest.raises(TypeError):
        cbdo.lyap("not a matrix", np.eye(2))
    with pytest.raises(ValueError, match="no unique solution"):
        cbdo.lyap([[1.0, 0.0], [0.0, -1.0]], np.eye(2))
    # an unstable mode no input reaches
    with pytest.raises(ValueError, match="stabilizable"):
        cbdo.care([[1.0, 0.0], [0.0, -1.0]], [[0.0], [1.0]], np.eye(2), [[1.0]])
    with pytest.raises(ValueError, match="symmetric"):
        cbdo.care([[-1.0, 0.0], [0.0, -1.0]], [[0.0], [1.0]], [[1.0, 2.0], [0.0, 1.0]], [[1.0]])
