"""Type stubs of the native half of cbdo (use the functions of ``cbdo``)."""

from typing import List, Optional, Tuple

import numpy as np
import numpy.typing as npt

def read_edges(path: str) -> npt.NDArray[np.int64]: ...
def generate(
    nodes: int, similarity: float, mean_degree: float, seed: int, comm_seed: int
) -> Tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]: ...
def cover_json(
    physical: npt.NDArray[np.int64],
    physical_origin: str,
    comm: npt.NDArray[np.int64],
    comm_origin: str,
    nodes: Optional[int],
    directed: bool,
    strategy: str,
    objective: str,
    n: int,
    restarts: int,
    seed: int,
    merge_limit: int,
    prune: bool,
    phase1_only: bool,
    time_limit: float,
) -> Tuple[str, List[str]]: ...
def lyap(a: npt.NDArray[np.float64], q: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]: ...
def dlyap(a: npt.NDArray[np.float64], q: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]: ...
def care(
    a: npt.NDArray[np.float64],
    b: npt.NDArray[np.float64],
    q: npt.NDArray[np.float64],
    r: npt.NDArray[np.float64],
) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.complex128], npt.NDArray[np.float64]]: ...
def dare(
    a: npt.NDArray[np.float64],
    b: npt.NDArray[np.float64],
    q: npt.NDArray[np.float64],
    r: npt.NDArray[np.float64],
) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.complex128], npt.NDArray[np.float64]]: ...
def place(
    a: npt.NDArray[np.float64],
    b: npt.NDArray[np.float64],
    re: npt.NDArray[np.float64],
    im: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]: ...
def ctrb(a: npt.NDArray[np.float64], b: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]: ...
def obsv(a: npt.NDArray[np.float64], c: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]: ...
def design_json(
    physical: npt.NDArray[np.int64],
    physical_origin: str,
    comm: npt.NDArray[np.int64],
    comm_origin: str,
    nodes: Optional[int],
    theta: float,
    gamma: Optional[float],
    seed: int,
    cover: str,
    controller: str,
    lqr_q: float,
    lqr_r: float,
    saturation: float,
    t_end: float,
    adaptive: Optional[Tuple[float, float]] = None,
) -> Tuple[str, List[str]]: ...
def simulate_json(
    design: str, samples: int, rtol: float, atol: float, method: str, rk4_step: float
) -> Tuple[
    str,
    npt.NDArray[np.float64],
    npt.NDArray[np.float64],
    npt.NDArray[np.float64],
    npt.NDArray[np.float64],
]: ...
def run_json(
    design: str,
    period: float,
    delay: float,
    jitter: float,
    loss: float,
    crashes: List[str],
    seed: int,
    samples: int,
    observer: str,
) -> Tuple[
    str,
    npt.NDArray[np.float64],
    npt.NDArray[np.float64],
    npt.NDArray[np.float64],
    npt.NDArray[np.float64],
]: ...
