//! Writing simulation outputs: trajectory CSV and summary JSON
//! (MODEL.md §8).

use std::io::Write;

use rayon::prelude::*;
use std::path::Path;

use serde_json::{json, Value};

use crate::scenario::Run;
use crate::simulate::Status;

/// Writes `t,x0_0,x0_1,...` (node-major; `x{node}_{component}`) with one
/// row per sample of the distributed run.
///
/// # Errors
/// I/O errors.
pub fn write_trajectory_csv(
    path: &Path,
    n: usize,
    times: &[f64],
    plant: &[Vec<f64>],
) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    let dim = plant.first().map_or(0, Vec::len);
    write!(w, "t")?;
    for k in 0..dim {
        write!(w, ",x{}_{}", k / n, k % n)?;
    }
    writeln!(w)?;
    // the rows are formatted side by side (most of the writing's time, at
    // a few thousand values a row), then written in order: the same bytes.
    // A batch of rows at a time, so that the text held is bounded
    let rows: Vec<(f64, &Vec<f64>)> = times.iter().copied().zip(plant).collect();
    let batch = (CSV_BATCH_VALUES / dim.max(1)).max(CSV_ROWS_PER_TASK);
    for rows in rows.chunks(batch) {
        let text: Vec<Vec<u8>> = rows
            .par_chunks(CSV_ROWS_PER_TASK)
            .map(|chunk| {
                let mut b = Vec::new();
                for &(t, x) in chunk {
                    // writing to a Vec cannot fail
                    let _ = write!(b, "{t}");
                    for v in x {
                        let _ = write!(b, ",{v:e}");
                    }
                    b.push(b'\n');
                }
                b
            })
            .collect();
        for b in &text {
            w.write_all(b)?;
        }
    }
    w.flush()
}

/// Values formatted before they are written (about 50 MB of text at most).
const CSV_BATCH_VALUES: usize = 2_000_000;

/// Rows per task of [`write_trajectory_csv`]'s formatting.
const CSV_ROWS_PER_TASK: usize = 8;

/// Writes `t,observer_error`: the 2-norm of all estimate errors
/// `x^_li^(p) - x_i` together at each sample.
///
/// # Errors
/// I/O errors.
pub fn write_observer_error_csv(path: &Path, times: &[f64], error: &[f64]) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "t,observer_error")?;
    for (t, e) in times.iter().zip(error) {
        writeln!(w, "{t},{e:e}")?;
    }
    w.flush()
}

/// The summary of a run as JSON: `status`, `t_stop`, `I_xr`, `I_xc`,
/// `observer_error_final` (MODEL.md §8), plus `gap`, `states`, the
/// divergence details and the integrator statistics; with adaptive
/// coupling (MODEL.md §4a) `adaptive_gains` (how many), `adaptive_gain_max`
/// and `adaptive_gain_mean`, the gains at `t_stop`.
pub fn summary_json(run: &Run, elapsed_s: f64) -> Value {
    let d = &run.distributed;
    let st = &d.stats;
    let mut o = json!({
        "status": match d.status { Status::Completed => "completed", Status::Diverged { .. } => "diverged" },
        "t_stop": d.t_stop,
        "I_xr": d.i_x,
        "I_xc": run.centralized.i_x,
        "gap": run.gap(),
        "observer_error_final": d.observer_error.last().copied().unwrap_or(f64::NAN),
        "states": run.dim,
        "elapsed_s": elapsed_s,
        "integrator": {
            "steps": st.steps, "rejected": st.rejected, "rhs_evaluations": st.rhs_evaluations,
            "jacobian_evaluations": st.jacobian_evaluations, "factorizations": st.factorizations,
            "solves": st.solves, "switch_steps": st.switch_steps, "solver_fallback": st.solver_fallback,
            "exponential_spans": st.spans,
        },
    });
    if let Status::Diverged { t, index, value } = d.status {
        o["divergence"] = json!({"t": t, "state_index": index, "value": value});
    }
    let g = &d.adaptive_gains;
    if !g.is_empty() {
        o["adaptive_gains"] = json!(g.len());
        o["adaptive_gain_max"] = json!(g.iter().copied().fold(f64::NEG_INFINITY, f64::max));
        o["adaptive_gain_mean"] = json!(g.iter().sum::<f64>() / g.len() as f64);
    }
    o
}
