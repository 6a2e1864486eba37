"""The cover-based distributed observer, from Python.

Covers (MODEL.md sections 2-3), the control toolbox (python-control's
names and conventions), designs (MODEL.md section 8) and closed-loop
simulations, computed by the same Rust code as the command-line program
``cbdo``: the same cover sets in the same order, and simulations whose
numbers are bit for bit those of ``cbdo simulate``.

Networks are given as a path to an edge list (``s,t`` per line), an
``(E, 2)`` integer array, or a networkx graph (integer nodes ``0..N-1``).

Bad input raises ``ValueError`` (``TypeError`` for a wrong type) with the
command-line program's message; a diverged simulation is a status, not an
exception. Long calls release the GIL; ``simulate`` and ``run`` stop on
Ctrl-C.
"""

from __future__ import annotations

import json
import os
import warnings
from typing import Any, Optional, Sequence, Tuple, Union

import numpy as np

from . import _cbdo

__all__ = [
    "read_edges",
    "generate",
    "cover",
    "lyap",
    "dlyap",
    "care",
    "dare",
    "lqr",
    "dlqr",
    "place",
    "ctrb",
    "obsv",
    "design",
    "simulate",
    "run",
    "plant_matrices",
    "to_statespace",
]

__version__ = "0.1.0"

Network = Any  # a path, an (E, 2) integer array or a networkx graph


def read_edges(path: Union[str, os.PathLike]) -> np.ndarray:
    """Read an edge list file: an ``(E, 2)`` int64 array, in file order.

    The format is the command-line program's: one ``s,t`` (or ``s t``)
    pair of 0-based node ids per line, ``#`` comments, repeats kept.

    Raises ``ValueError`` naming the file and line of a bad entry.
    """
    return _cbdo.read_edges(os.fspath(path))


def generate(
    nodes: int,
    *,
    similarity: float = 0.85,
    mean_degree: float = 3.0,
    seed: int = 1,
    comm_seed: Optional[int] = None,
) -> Tuple[np.ndarray, np.ndarray]:
    """The networks of ``cbdo generate``: ``(physical, comm)`` edge arrays.

    A grid-like physical network of ``nodes`` nodes with the given mean
    degree, from ``seed``, and a communication network sharing about
    ``similarity`` of its edges (S_pc), from ``comm_seed`` (default
    ``seed + 1``): the same edges as ``cbdo generate --nodes N
    --similarity S --mean-degree D --seed SEED``. ``cbdo demo --seed S``'s
    networks are ``generate(47, seed=S, comm_seed=S + 7)``.
    """
    cs = int(seed) + 1 if comm_seed is None else int(comm_seed)
    return _cbdo.generate(int(nodes), float(similarity), float(mean_degree), int(seed), cs % 2**64)


def _is_networkx(g: Any) -> bool:
    return hasattr(g, "edges") and hasattr(g, "nodes") and hasattr(g, "is_directed")


def _edges(x: Network, name: str) -> Tuple[np.ndarray, str]:
    """An edge array and the name its errors carry."""
    if isinstance(x, (str, os.PathLike)):
        path = os.fspath(x)
        return _cbdo.read_edges(path), path
    if _is_networkx(x):
        pairs = list(x.edges())
        for u, v in pairs:
            if not (_is_int(u) and _is_int(v)):
                raise TypeError(
                    f"{name}: networkx nodes must be integers 0..N-1, got the edge ({u!r}, {v!r}); "
                    "relabel with networkx.convert_node_labels_to_integers"
                )
        arr = np.array(pairs, dtype=np.int64).reshape(-1, 2)
        return arr, name
    arr = np.asarray(x)
    if arr.size == 0:
        return np.zeros((0, 2), dtype=np.int64), name
    if arr.dtype.kind not in "iu":
        raise TypeError(f"{name}: an edge array holds integers, got dtype {arr.dtype}")
    if arr.ndim != 2:
        raise ValueError(f"{name}: an edge array has shape (E, 2), got {arr.shape}")
    return np.ascontiguousarray(arr, dtype=np.int64), name


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _node_count(nodes: Optional[int], *graphs: Network) -> Optional[int]:
    """``nodes``, or for networkx graphs their largest node + 1 (so that
    isolated nodes count)."""
    if nodes is not None:
        return _count(nodes)
    counts = [
        max((int(v) for v in g.nodes() if _is_int(v)), default=-1) + 1
        for g in graphs
        if _is_networkx(g)
    ]
    return max(counts) if counts and max(counts) > 0 else None


def _count(nodes: Any) -> int:
    if not _is_int(nodes):
        raise TypeError(f"nodes must be an integer, got {type(nodes).__name__}")
    if nodes < 1:
        raise ValueError(f"nodes must be at least 1, got {nodes}")
    return int(nodes)


def _warn(messages: Sequence[str]) -> None:
    for m in messages:
        warnings.warn(m, stacklevel=3)


def cover(
    physical: Network,
    comm: Network,
    *,
    nodes: Optional[int] = None,
    directed: Optional[bool] = None,
    strategy: str = "paper",
    objective: str = "total",
    restarts: int = 0,
    seed: int = 0,
    merge_limit: int = 4096,
    prune: bool = False,
    phase1_only: bool = False,
    n: int = 2,
    time_limit: float = 60.0,
) -> dict:
    """The cover of a network pair and every check of it (``cbdo cover``).

    ``strategy``: ``"paper"`` (MODEL.md section 3), ``"pair-merge"`` or
    ``"exact"``; ``objective``: ``"total"``, ``"max"``, ``"mix:W"`` or
    ``"budget:S"``; ``directed``: read physical edges ``s, t`` as "s's
    state enters t's dynamics" (default: whether ``physical`` is a
    networkx DiGraph). ``n`` is the state dimension per node, for the
    statistics.

    Returns the dict of ``cbdo cover --json``: ``sets`` (lists of node ids,
    the same sets in the same order), ``d`` (observer nodes per agent),
    ``valid``, ``validity_errors``, ``pareto_moves``, ``stats``,
    ``similarity``, ``messages``, ``lower_bound_improved``, ...
    """
    if directed is None:
        directed = bool(_is_networkx(physical) and physical.is_directed())
    count = _node_count(nodes, physical, comm)
    (pe, po), (ce, co) = _edges(physical, "physical"), _edges(comm, "comm")
    text, messages = _cbdo.cover_json(
        pe, po, ce, co, count, bool(directed), str(strategy), str(objective), int(n),
        int(restarts), int(seed), int(merge_limit), bool(prune), bool(phase1_only),
        float(time_limit),
    )
    _warn(messages)
    return json.loads(text)


def _matrix(name: str, a: Any) -> np.ndarray:
    try:
        m = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{name} must be a real matrix: {e}") from None
    if m.ndim == 0:
        m = m.reshape(1, 1)
    elif m.ndim == 1:
        m = m.reshape(-1, 1) if name in ("B",) else m.reshape(1, -1)
    if m.ndim != 2:
        raise ValueError(f"{name} must be a matrix, got an array of shape {m.shape}")
    return np.ascontiguousarray(m)


def lyap(A: Any, Q: Any) -> np.ndarray:
    """``X`` solving ``A X + X A^T + Q = 0`` (python-control's ``lyap``).

    Checked: the relative residual is at most 1e-8.
    """
    return _cbdo.lyap(_matrix("A", A), _matrix("Q", Q))


def dlyap(A: Any, Q: Any) -> np.ndarray:
    """``X`` solving ``A X A^T - X + Q = 0`` (python-control's ``dlyap``)."""
    return _cbdo.dlyap(_matrix("A", A), _matrix("Q", Q))


def _weights(B: np.ndarray, R: Any) -> np.ndarray:
    return np.eye(B.shape[1]) if R is None else _matrix("R", R)


def care(A: Any, B: Any, Q: Any, R: Any = None) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``X, L, G = care(A, B, Q, R)``: the stabilizing solution of
    ``A^T X + X A - X B R^-1 B^T X + Q = 0``, the closed-loop poles
    ``eig(A - B G)`` and the gain ``G = R^-1 B^T X`` (python-control's
    ``care``; ``R`` defaults to the identity)."""
    A, B = _matrix("A", A), _matrix("B", B)
    return _cbdo.care(A, B, _matrix("Q", Q), _weights(B, R))


def dare(A: Any, B: Any, Q: Any, R: Any = None) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``X, L, G = dare(A, B, Q, R)``: the stabilizing solution of
    ``A^T X A - X - A^T X B (R + B^T X B)^-1 B^T X A + Q = 0``, the poles of
    ``A - B G`` and ``G = (R + B^T X B)^-1 B^T X A``."""
    A, B = _matrix("A", A), _matrix("B", B)
    return _cbdo.dare(A, B, _matrix("Q", Q), _weights(B, R))


def lqr(A: Any, B: Any, Q: Any, R: Any = None) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``K, S, E = lqr(A, B, Q, R)``: the gain of ``u = -K x`` minimising
    ``integral x^T Q x + u^T R u``, the Riccati solution and the
    closed-loop poles (python-control's ``lqr``, without ``N``)."""
    X, L, G = care(A, B, Q, R)
    return G, X, L


def dlqr(A: Any, B: Any, Q: Any, R: Any = None) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``K, S, E = dlqr(A, B, Q, R)``: the discrete-time ``lqr``."""
    X, L, G = dare(A, B, Q, R)
    return G, X, L


def place(A: Any, B: Any, p: Any) -> np.ndarray:
    """``K`` with ``eig(A - B K) = p`` (python-control's ``place``): any
    number of inputs (Kautsky-Nichols-Van Dooren); complex poles come in
    conjugate pairs. Checked: the poles reached match to 1e-6 (relative)."""
    poles = np.atleast_1d(np.asarray(p, dtype=np.complex128))
    return _cbdo.place(
        _matrix("A", A), _matrix("B", B),
        np.ascontiguousarray(poles.real), np.ascontiguousarray(poles.imag),
    )


def ctrb(A: Any, B: Any) -> np.ndarray:
    """The controllability matrix ``[B, AB, ..., A^(n-1) B]``."""
    return _cbdo.ctrb(_matrix("A", A), _matrix("B", B))


def obsv(A: Any, C: Any) -> np.ndarray:
    """The observability matrix ``[C; CA; ...; CA^(n-1)]``."""
    return _cbdo.obsv(_matrix("A", A), _matrix("C", C))


def design(
    physical: Network,
    comm: Network,
    *,
    theta: float = 15.0,
    gamma: Optional[float] = None,
    seed: int = 1,
    cover: str = "paper",
    controller: str = "decoupling",
    lqr_q: float = 1.0,
    lqr_r: float = 1.0,
    saturation: float = 5.0,
    t_end: float = 10.0,
    nodes: Optional[int] = None,
    adaptive: Union[None, float, Tuple[float, float]] = None,
) -> dict:
    """The paper's example system on the given networks: the design file
    of MODEL.md section 8, as ``cbdo design`` writes it (``provenance``
    aside).

    The system is the frequency loop of droop-controlled microgrids
    (MODEL.md section 7, parameters from ``seed``) with the ``controller``
    (``"decoupling"``, ``"lqr"`` or ``"localized-lqr:K"``), the high-gain
    observers at ``theta`` (``gamma = 100 theta^2`` unless given) and the
    ``cover`` (``"paper"``, ``"pair-merge"`` or ``"full"``: the
    traditional observer). The dict carries Theorem 1's ``theta_min``,
    ``gamma_min`` and ``gamma_margin`` (MODEL.md section 4).

    ``adaptive`` (``kappa`` or ``(kappa, g0)``) asks for the adaptive
    coupling of MODEL.md section 4a, as ``cbdo design --adaptive``: the key
    ``adaptive`` of the dict; :func:`simulate` then reports the final
    gains (``adaptive_gain_max``, ``adaptive_gain_mean``).
    """
    if adaptive is None:
        ad = None
    elif isinstance(adaptive, (int, float)):
        ad = (float(adaptive), 0.0)
    else:
        kappa, g0 = adaptive
        ad = (float(kappa), float(g0))
    count = _node_count(nodes, physical, comm)
    (pe, po), (ce, co) = _edges(physical, "physical"), _edges(comm, "comm")
    text, messages = _cbdo.design_json(
        pe, po, ce, co, count, float(theta), None if gamma is None else float(gamma),
        int(seed), str(cover), str(controller), float(lqr_q), float(lqr_r),
        float(saturation), float(t_end), ad,
    )
    _warn(messages)
    return json.loads(text)


def _design_text(d: Any) -> str:
    if isinstance(d, dict):
        return json.dumps(d, allow_nan=False)
    if isinstance(d, (str, os.PathLike)):
        path = os.fspath(d)
        try:
            with open(path, encoding="utf-8") as f:
                return f.read()
        except OSError as e:
            raise ValueError(f"{path}: {e.strerror}") from None
    raise TypeError(f"design must be a dict or a path, got {type(d).__name__}")


def simulate(
    design: Any,
    *,
    samples: int = 201,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    method: str = "exp",
    rk4_step: float = 1e-5,
) -> dict:
    """Simulate a design (a dict from :func:`design`, or a design file's
    path): the cover-based closed loop and the centralized reference
    ``u = K x`` from the same ``x(0)``, as ``cbdo simulate``.

    Returns the summary's keys (``status``, ``t_stop``, ``I_xr``,
    ``I_xc``, ``gap``, ``observer_error_final``, ``states``,
    ``elapsed_s``, ``integrator``, and ``divergence`` when the loop
    diverged) and the numpy arrays ``t`` (``samples`` times from 0 to
    ``t_end``, fewer if the run diverged), ``x`` (the plant state under the
    distributed law, one row per time, node-major), ``observer_error``
    (the norm of all estimate errors) and ``x_c`` (the centralized
    reference at the same times). The numbers are
    bit for bit those of ``cbdo simulate --samples`` with the same
    tolerances. ``method`` is ``"exp"`` (the default: exact exponential
    spans on the long linear pieces, the BDF between them), ``"bdf"`` (the
    BDF alone) or ``"rk4"`` (fixed step ``rk4_step``), as ``cbdo simulate
    --method``.
    """
    if not _is_int(samples):
        raise TypeError(f"samples must be an integer, got {type(samples).__name__}")
    summary, t, x, err, xc = _cbdo.simulate_json(
        _design_text(design), int(samples), float(rtol), float(atol), str(method),
        float(rk4_step),
    )
    out = json.loads(summary)
    out["t"], out["x"], out["observer_error"], out["x_c"] = t, x, err, xc
    return out


def run(
    design: Any,
    *,
    period: float,
    delay: float = 0.0,
    jitter: float = 0.0,
    loss: float = 0.0,
    crashes: Sequence[str] = (),
    seed: int = 0,
    samples: int = 201,
    observer: str = "emulation",
) -> dict:
    """Run a design as sampled-data agents that share nothing but messages
    (MODEL.md section 9), in this process: ``cbdo run --transport local``.

    Every agent advances its estimates at ``t_k = k period`` (which must
    divide ``t_end``) and holds its neighbours' newest usable messages;
    messages are delayed by ``delay`` seconds (rounded to whole samples)
    plus a uniform ``[0, jitter]``, lost with probability ``loss``, and
    agents crash: ``crashes`` like ``["4@2..3:warm"]`` (agent 4 down on
    [2, 3) s, restarting with its estimates kept; ``:cold`` resets them).
    All draws come from ``seed``: the same arguments give the same bits.
    ``observer``: ``"emulation"`` (section 9) or ``"discrete"`` (9a).

    Returns the keys of ``cbdo run``'s summary.json (``status``,
    ``I_xr``, ``I_xc``, ``messages_sent``, ``messages_lost``,
    ``bytes_per_agent_per_second``, ...) and the numpy arrays ``t``, ``x``,
    ``observer_error`` and ``x_c`` (the centralized law at the same
    times). For agents in separate processes over Zenoh use the
    command-line program (``cbdo run --transport zenoh``). Releases the
    GIL; Ctrl-C stops it (``KeyboardInterrupt``).
    """
    if not _is_int(samples) or not _is_int(seed):
        raise TypeError("samples and seed must be integers")
    if isinstance(crashes, str):
        crashes = [crashes]
    summary, t, x, err, xc = _cbdo.run_json(
        _design_text(design), float(period), float(delay), float(jitter), float(loss),
        [str(c) for c in crashes], int(seed), int(samples), str(observer),
    )
    out = json.loads(summary)
    out["t"], out["x"], out["observer_error"], out["x_c"] = t, x, err, xc
    return out


def _blocks(entries: Sequence[dict], rows: int, cols: int, nodes: int) -> np.ndarray:
    m = np.zeros((rows * nodes, cols * nodes))
    for b in entries:
        i, j = b["i"], b["j"]
        m[i * rows:(i + 1) * rows, j * cols:(j + 1) * cols] = np.asarray(b["value"], dtype=float)
    return m


def _block_diagonal(per_node: Sequence[Any], rows: int, cols: int) -> np.ndarray:
    m = np.zeros((rows * len(per_node), cols * len(per_node)))
    for i, v in enumerate(per_node):
        m[i * rows:(i + 1) * rows, i * cols:(i + 1) * cols] = np.asarray(v, dtype=float)
    return m


def plant_matrices(design: dict) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The plant's ``A``, ``B``, ``C`` (dense, node-major) and the
    controller ``K`` (``u = K x``) of a design dict."""
    N, n, m, p = design["nodes"], design["n"], design["m"], design["p"]
    A = _blocks(design["A"], n, n, N)
    B = _block_diagonal(design["B"], n, m)
    C = _block_diagonal(design["C"], p, n)
    K = _blocks(design["K"], m, n, N)
    return A, B, C, K


def to_statespace(design: dict):
    """The plant of a design as a python-control ``StateSpace``
    (``x' = A x + B u``, ``y = C x``); needs python-control
    (``pip install control``)."""
    try:
        import control
    except ImportError:
        raise ImportError("to_statespace needs python-control: pip install control") from None
    A, B, C, _ = plant_matrices(design)
    return control.ss(A, B, C, np.zeros((C.shape[0], B.shape[1])))
