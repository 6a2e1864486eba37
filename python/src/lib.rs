//! `cbdo._cbdo`: the native half of the Python package `cbdo`.
//!
//! Every function here takes and returns plain values (numpy arrays,
//! numbers, strings, JSON text); the Python half (`cbdo/__init__.py`)
//! accepts paths, arrays and networkx graphs, turns JSON into dicts and
//! documents the API. Errors of the input raise `ValueError` with the
//! command-line program's message; long calls release the GIL, and the
//! simulation stops on Ctrl-C (`KeyboardInterrupt`).

use std::sync::Mutex;
use std::time::{Duration, Instant};

use closed_loop::design_file::Design;
use closed_loop::integrate::{Flow, Method, Reporting};
use closed_loop::scenario::{example_on, run_design, Controller, CoverKind};
use cover_graph::{network_pair, EdgeList, NamedList, NetworkPair};
use cover_solver::{CoverJob, CoverProblem};
use faer::Mat;
use numpy::ndarray::Array2;
use numpy::{Complex64, IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// `ValueError` with `e`'s message.
fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// An `(E, 2)` integer array as an edge list; `origin` names it in errors.
fn edge_list(a: &PyReadonlyArray2<'_, i64>, origin: &str) -> PyResult<EdgeList> {
    let v = a.as_array();
    if v.ncols() != 2 {
        return Err(value_error(format!(
            "{origin}: an edge array has 2 columns (s, t), got shape ({}, {})",
            v.nrows(),
            v.ncols()
        )));
    }
    let id = |row: usize, x: i64| {
        u32::try_from(x).map_err(|_| {
            value_error(format!(
                "{origin}: row {row}: node id {x} is not in [0, 4294967295]"
            ))
        })
    };
    let edges = v
        .rows()
        .into_iter()
        .enumerate()
        .map(|(r, e)| Ok((id(r, e[0])?, id(r, e[1])?)))
        .collect::<PyResult<Vec<_>>>()?;
    Ok(EdgeList { edges })
}

/// The two networks of MODEL.md §1 from edge arrays.
fn networks(
    physical: (&EdgeList, &str),
    comm: (&EdgeList, &str),
    nodes: Option<usize>,
    directed: bool,
) -> PyResult<NetworkPair> {
    let p = NamedList {
        list: physical.0,
        origin: physical.1,
    };
    let c = NamedList {
        list: comm.0,
        origin: comm.1,
    };
    network_pair(p, c, nodes, directed).map_err(value_error)
}

/// read_edges(path) -> ndarray (E, 2) int64: an edge list file (MODEL.md's
/// format: `s,t` per line, `#` comments).
#[pyfunction]
fn read_edges<'py>(py: Python<'py>, path: &str) -> PyResult<Bound<'py, PyArray2<i64>>> {
    let list = py.detach(|| EdgeList::read(path)).map_err(value_error)?;
    edges_to_numpy(py, &list)
}

fn edges_to_numpy<'py>(py: Python<'py>, list: &EdgeList) -> PyResult<Bound<'py, PyArray2<i64>>> {
    let flat: Vec<i64> = list
        .edges
        .iter()
        .flat_map(|&(s, t)| [i64::from(s), i64::from(t)])
        .collect();
    let a = Array2::from_shape_vec((list.edges.len(), 2), flat).map_err(value_error)?;
    Ok(a.into_pyarray(py))
}

/// An `(E, 2)` edge array.
type Edges<'py> = Bound<'py, PyArray2<i64>>;

/// `cbdo generate`'s networks: a grid-like physical network of `nodes`
/// nodes with mean degree `mean_degree`, and a communication network that
/// shares about `similarity` of its edges (from `comm_seed`).
#[pyfunction]
fn generate<'py>(
    py: Python<'py>,
    nodes: usize,
    similarity: f64,
    mean_degree: f64,
    seed: u64,
    comm_seed: u64,
) -> PyResult<(Edges<'py>, Edges<'py>)> {
    if !(2..=10_000_000).contains(&nodes) {
        return Err(value_error(format!(
            "nodes must be in [2, 10000000], got {nodes}"
        )));
    }
    within("similarity", similarity, 0.0, 1.0, false)?;
    within("mean_degree", mean_degree, 2.0, 1e9, false)?;
    let (phys, comm) = py.detach(|| {
        let phys = cover_graph::random_grid(nodes, mean_degree, seed);
        let comm = cover_graph::rewire_communication(nodes, &phys, similarity, comm_seed);
        (phys, comm)
    });
    Ok((edges_to_numpy(py, &phys)?, edges_to_numpy(py, &comm)?))
}

/// The cover job of `cbdo cover` on two edge arrays; the report as JSON
/// text (`cbdo cover --json`'s content).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (physical, physical_origin, comm, comm_origin, nodes, directed, strategy, objective, n, restarts, seed, merge_limit, prune, phase1_only, time_limit))]
fn cover_json(
    py: Python<'_>,
    physical: PyReadonlyArray2<'_, i64>,
    physical_origin: &str,
    comm: PyReadonlyArray2<'_, i64>,
    comm_origin: &str,
    nodes: Option<usize>,
    directed: bool,
    strategy: &str,
    objective: &str,
    n: usize,
    restarts: usize,
    seed: u64,
    merge_limit: usize,
    prune: bool,
    phase1_only: bool,
    time_limit: f64,
) -> PyResult<(String, Vec<String>)> {
    let pl = edge_list(&physical, physical_origin)?;
    let cl = edge_list(&comm, comm_origin)?;
    let time_limit = Duration::try_from_secs_f64(time_limit)
        .ok()
        .filter(|d| !d.is_zero())
        .ok_or_else(|| value_error("time_limit must be a positive number of seconds"))?;
    let job = CoverJob {
        strategy: strategy.parse().map_err(value_error)?,
        objective: cover_solver::job::parse_objective(objective).map_err(value_error)?,
        n,
        phase1_only,
        merge_limit,
        prune,
        restarts,
        seed,
        time_limit,
    };
    py.detach(|| {
        let pair = networks((&pl, physical_origin), (&cl, comm_origin), nodes, directed)?;
        let problem = CoverProblem::new(&pair.physical, &pair.comm).map_err(value_error)?;
        let report = job.run(&problem, &|_| {}).map_err(value_error)?;
        let text = serde_json::to_string(&report).map_err(value_error)?;
        Ok((text, pair.warnings))
    })
}

fn to_mat(a: &PyReadonlyArray2<'_, f64>) -> Mat<f64> {
    let v = a.as_array();
    Mat::from_fn(v.nrows(), v.ncols(), |i, j| v[[i, j]])
}

fn to_numpy<'py>(py: Python<'py>, m: &Mat<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]).into_pyarray(py)
}

fn poles_to_numpy<'py>(py: Python<'py>, p: &[(f64, f64)]) -> Bound<'py, PyArray1<Complex64>> {
    p.iter()
        .map(|&(re, im)| Complex64::new(re, im))
        .collect::<Vec<_>>()
        .into_pyarray(py)
}

type Riccati<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<Complex64>>,
    Bound<'py, PyArray2<f64>>,
);

/// lyap(A, Q): X with A X + X Aᵀ + Q = 0.
#[pyfunction]
fn lyap<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    q: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (a, q) = (to_mat(&a), to_mat(&q));
    let x = py
        .detach(|| observer_design::lyap(a.as_ref(), q.as_ref()))
        .map_err(value_error)?;
    Ok(to_numpy(py, &x))
}

/// dlyap(A, Q): X with A X Aᵀ − X + Q = 0.
#[pyfunction]
fn dlyap<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    q: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (a, q) = (to_mat(&a), to_mat(&q));
    let x = py
        .detach(|| observer_design::dlyap(a.as_ref(), q.as_ref()))
        .map_err(value_error)?;
    Ok(to_numpy(py, &x))
}

type RiccatiFn = fn(
    faer::MatRef<'_, f64>,
    faer::MatRef<'_, f64>,
    faer::MatRef<'_, f64>,
    faer::MatRef<'_, f64>,
) -> Result<observer_design::Riccati, observer_design::DesignError>;

/// One Riccati solve as python-control returns it: `(X, poles, K)`.
fn riccati<'py>(
    py: Python<'py>,
    f: RiccatiFn,
    m: [&PyReadonlyArray2<'py, f64>; 4],
) -> PyResult<Riccati<'py>> {
    let [a, b, q, r] = m.map(to_mat);
    let s = py
        .detach(|| f(a.as_ref(), b.as_ref(), q.as_ref(), r.as_ref()))
        .map_err(value_error)?;
    Ok((
        to_numpy(py, &s.x),
        poles_to_numpy(py, &s.poles),
        to_numpy(py, &s.k),
    ))
}

/// care(A, B, Q, R) -> (X, L, G): the stabilizing solution, the closed-loop
/// poles and the gain.
#[pyfunction]
fn care<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
    q: PyReadonlyArray2<'py, f64>,
    r: PyReadonlyArray2<'py, f64>,
) -> PyResult<Riccati<'py>> {
    riccati(py, observer_design::care, [&a, &b, &q, &r])
}

/// dare(A, B, Q, R) -> (X, L, G).
#[pyfunction]
fn dare<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
    q: PyReadonlyArray2<'py, f64>,
    r: PyReadonlyArray2<'py, f64>,
) -> PyResult<Riccati<'py>> {
    riccati(py, observer_design::dare, [&a, &b, &q, &r])
}

/// place(A, B, poles_re, poles_im) -> K with eig(A − B K) = poles.
#[pyfunction]
fn place<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
    re: PyReadonlyArray1<'py, f64>,
    im: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (a, b) = (to_mat(&a), to_mat(&b));
    let poles: Vec<(f64, f64)> = re
        .as_array()
        .iter()
        .zip(im.as_array().iter())
        .map(|(&r, &i)| (r, i))
        .collect();
    let k = py
        .detach(|| observer_design::place(a.as_ref(), b.as_ref(), &poles))
        .map_err(value_error)?;
    Ok(to_numpy(py, &k))
}

/// ctrb(A, B) = [B, AB, ..., A^{n-1}B].
#[pyfunction]
fn ctrb<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let c = observer_design::ctrb(to_mat(&a).as_ref(), to_mat(&b).as_ref()).map_err(value_error)?;
    Ok(to_numpy(py, &c))
}

/// obsv(A, C) = [C; CA; ...; CA^{n-1}].
#[pyfunction]
fn obsv<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    c: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let o = observer_design::obsv(to_mat(&a).as_ref(), to_mat(&c).as_ref()).map_err(value_error)?;
    Ok(to_numpy(py, &o))
}

/// `v` in `[lo, hi]`, else a `ValueError` naming the keyword.
fn within(name: &str, v: f64, lo: f64, hi: f64, open_low: bool) -> PyResult<f64> {
    let low_ok = if open_low { v > lo } else { v >= lo };
    if low_ok && v <= hi {
        return Ok(v);
    }
    let l = if open_low { "(" } else { "[" };
    Err(value_error(format!(
        "{name} must be in {l}{lo:e}, {hi:e}], got {v}"
    )))
}

/// The design of `cbdo design` on two edge arrays: the design file
/// (MODEL.md §8) as JSON text, and the messages `cbdo design` prints.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (physical, physical_origin, comm, comm_origin, nodes, theta, gamma, seed, cover, controller, lqr_q, lqr_r, saturation, t_end, adaptive=None))]
fn design_json(
    py: Python<'_>,
    physical: PyReadonlyArray2<'_, i64>,
    physical_origin: &str,
    comm: PyReadonlyArray2<'_, i64>,
    comm_origin: &str,
    nodes: Option<usize>,
    theta: f64,
    gamma: Option<f64>,
    seed: u64,
    cover: &str,
    controller: &str,
    lqr_q: f64,
    lqr_r: f64,
    saturation: f64,
    t_end: f64,
    adaptive: Option<(f64, f64)>,
) -> PyResult<(String, Vec<String>)> {
    within("theta", theta, 1.0, 1e8, false)?;
    let adaptive = adaptive
        .map(|(kappa, g0)| {
            let a = closed_loop::adaptive::AdaptiveCoupling { kappa, g0 };
            a.check()
                .map(|()| a)
                .map_err(|m| value_error(format!("adaptive: {m}")))
        })
        .transpose()?;
    if let Some(g) = gamma {
        within("gamma", g, 0.0, 1e30, true)?;
    }
    for (name, v) in [
        ("lqr_q", lqr_q),
        ("lqr_r", lqr_r),
        ("saturation", saturation),
        ("t_end", t_end),
    ] {
        within(name, v, 0.0, 1e9, true)?;
    }
    let kind = match cover {
        "paper" => CoverKind::Paper,
        "full" => CoverKind::Full,
        "pair-merge" => CoverKind::PairMerge,
        _ => {
            return Err(value_error(format!(
                "cover must be paper, full or pair-merge, got '{cover}'"
            )))
        }
    };
    let ctl = Controller::parse(controller, lqr_q, lqr_r).map_err(value_error)?;
    let pl = edge_list(&physical, physical_origin)?;
    let cl = edge_list(&comm, comm_origin)?;
    py.detach(|| {
        let pair = networks((&pl, physical_origin), (&cl, comm_origin), nodes, false)?;
        let messages = pair.warnings;
        let mut sc = example_on(pair.physical, pair.comm, kind, seed).map_err(value_error)?;
        sc.saturation = saturation;
        sc.t_end = t_end;
        let truncation = sc.use_controller(ctl).map_err(value_error)?;
        let (mut design, mut extra) = sc.design_file(theta, gamma).map_err(value_error)?;
        design.adaptive = adaptive;
        // the reports' drawing, as `cbdo design` keeps it
        design.layout = design.drawing_layout();
        extra.push((
            "provenance",
            serde_json::json!({
                "tool": format!("cbdo (Python) {}", env!("CARGO_PKG_VERSION")),
                "system": "microgrid frequency loop (MODEL.md section 7)",
                "physical": physical_origin,
                "comm": comm_origin,
                "seed": seed,
                "cover": cover,
                "controller": ctl.name(),
            }),
        ));
        extra.extend(
            truncation
                .as_ref()
                .map(closed_loop::scenario::truncation_key),
        );
        let text = serde_json::to_string(&design.to_json(&extra)).map_err(value_error)?;
        Ok((text, messages))
    })
}

/// How often a simulation looks for Ctrl-C.
const SIGNAL_CHECK: Duration = Duration::from_millis(50);

/// Ctrl-C between the steps or samples of a long call: at most every
/// [`SIGNAL_CHECK`] it takes the GIL and asks Python for a pending signal,
/// keeping the exception for the caller to raise.
struct Interrupt {
    state: Mutex<(Instant, Option<PyErr>)>,
}

impl Interrupt {
    fn new() -> Self {
        Self {
            state: Mutex::new((Instant::now(), None)),
        }
    }

    /// Whether to go on.
    fn go_on(&self) -> bool {
        let Ok(mut s) = self.state.lock() else {
            return true;
        };
        if s.1.is_some() {
            return false;
        }
        if s.0.elapsed() < SIGNAL_CHECK {
            return true;
        }
        s.0 = Instant::now();
        match Python::attach(|py| py.check_signals()) {
            Ok(()) => true,
            Err(e) => {
                s.1 = Some(e);
                false
            }
        }
    }

    /// The exception of a signal that stopped the call.
    fn pending(self) -> Option<PyErr> {
        self.state.into_inner().ok().and_then(|s| s.1)
    }
}

type Simulated<'py> = (
    String,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f64>>,
);

/// Rows of equal length as one `(rows, cols)` array (one copy).
fn rows_to_numpy<'py>(py: Python<'py>, rows: Vec<Vec<f64>>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (r, c) = (rows.len(), rows.first().map_or(0, Vec::len));
    let flat: Vec<f64> = rows.into_iter().flatten().collect();
    let a = Array2::from_shape_vec((r, c), flat).map_err(value_error)?;
    Ok(a.into_pyarray(py))
}

/// `cbdo simulate` on a design file's text: the summary (JSON text) and
/// the samples `t`, `x` (samples x N n), `observer_error` and the
/// centralized reference's `x_c` at the same times.
#[pyfunction]
#[pyo3(signature = (design, samples, rtol, atol, method, rk4_step))]
fn simulate_json<'py>(
    py: Python<'py>,
    design: &str,
    samples: usize,
    rtol: f64,
    atol: f64,
    method: &str,
    rk4_step: f64,
) -> PyResult<Simulated<'py>> {
    if !(2..=10_000_000).contains(&samples) {
        return Err(value_error(format!(
            "samples must be in [2, 10000000], got {samples}"
        )));
    }
    within("rtol", rtol, 0.0, 1.0 - f64::EPSILON, true)?;
    within("atol", atol, 0.0, 1.0 - f64::EPSILON, true)?;
    within("rk4_step", rk4_step, 0.0, 1e9, true)?;
    let method = Method::parse(method, rtol, atol, rk4_step).map_err(value_error)?;
    let inner = method.integrator();
    let design = Design::parse(design).map_err(|e| value_error(format!("design: {e}")))?;
    let interrupt = Interrupt::new();
    let report = |_t: f64| match interrupt.go_on() {
        true => Flow::Continue,
        false => Flow::Stop,
    };
    let integ = Reporting {
        inner,
        report: &report,
    };
    let (run, elapsed) = py.detach(|| {
        let t0 = Instant::now();
        let run = run_design(&design, &integ, samples);
        (run, t0.elapsed().as_secs_f64())
    });
    if let Some(e) = interrupt.pending() {
        return Err(e);
    }
    let run = run.map_err(value_error)?;
    let summary = closed_loop::output::summary_json(&run, elapsed);
    let (d, c) = (run.distributed, run.centralized);
    Ok((
        summary.to_string(),
        d.times.into_pyarray(py),
        rows_to_numpy(py, d.plant)?,
        d.observer_error.into_pyarray(py),
        rows_to_numpy(py, c.plant)?,
    ))
}

/// `cbdo run` with the in-process transport (MODEL.md §9): the summary
/// (JSON text) and the recorded `t`, `x`, `observer_error` and the
/// centralized `x_c` at the same times.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (design, period, delay, jitter, loss, crashes, seed, samples, observer))]
fn run_json<'py>(
    py: Python<'py>,
    design: &str,
    period: f64,
    delay: f64,
    jitter: f64,
    loss: f64,
    crashes: Vec<String>,
    seed: u64,
    samples: usize,
    observer: &str,
) -> PyResult<Simulated<'py>> {
    use agent_runtime::{Crash, FaultSpec, InProcess, ObserverKind, RunSettings};
    let observer = match observer {
        "emulation" => ObserverKind::Emulation,
        "discrete" => ObserverKind::Discrete,
        _ => {
            return Err(value_error(format!(
                "observer must be emulation or discrete, got '{observer}'"
            )))
        }
    };
    let crashes = crashes
        .iter()
        .map(|c| {
            c.parse::<Crash>()
                .map_err(|e| value_error(format!("crash {e}")))
        })
        .collect::<PyResult<Vec<_>>>()?;
    let settings = RunSettings {
        period,
        samples,
        faults: FaultSpec {
            delay,
            jitter,
            loss,
            crashes,
            seed,
        },
        blowup: 1e6,
        realtime: false,
        observer,
    };
    let design = Design::parse(design).map_err(|e| value_error(format!("design: {e}")))?;
    let interrupt = Interrupt::new();
    let (out, reference) = py
        .detach(|| {
            let mut go_on = |_t: f64| interrupt.go_on();
            let run =
                agent_runtime::runtime::run_until(&design, &settings, &mut InProcess, &mut go_on)
                    .map_err(value_error)?;
            let Some(out) = run else {
                return Ok(None);
            };
            let reference = agent_runtime::report::centralized_reference(&design, &out)
                .map_err(|e| value_error(format!("the centralized reference: {e}")))?;
            Ok::<_, PyErr>(Some((out, reference)))
        })?
        .ok_or_else(|| {
            interrupt
                .pending()
                .unwrap_or_else(|| value_error("the run was interrupted"))
        })?;
    let summary =
        agent_runtime::report::summary_json(&settings, "local", 1, &design, &out, reference.i_x);
    Ok((
        summary.to_string(),
        out.times.into_pyarray(py),
        rows_to_numpy(py, out.plant)?,
        out.observer_error.into_pyarray(py),
        rows_to_numpy(py, reference.plant)?,
    ))
}

/// The native module.
#[pymodule]
fn _cbdo(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(read_edges, m)?)?;
    m.add_function(wrap_pyfunction!(generate, m)?)?;
    m.add_function(wrap_pyfunction!(cover_json, m)?)?;
    m.add_function(wrap_pyfunction!(lyap, m)?)?;
    m.add_function(wrap_pyfunction!(dlyap, m)?)?;
    m.add_function(wrap_pyfunction!(care, m)?)?;
    m.add_function(wrap_pyfunction!(dare, m)?)?;
    m.add_function(wrap_pyfunction!(place, m)?)?;
    m.add_function(wrap_pyfunction!(ctrb, m)?)?;
    m.add_function(wrap_pyfunction!(obsv, m)?)?;
    m.add_function(wrap_pyfunction!(design_json, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_json, m)?)?;
    m.add_function(wrap_pyfunction!(run_json, m)?)?;
    Ok(())
}
