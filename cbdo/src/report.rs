//! `report.html` of `cbdo simulate`, `cbdo run` and `cbdo demo`: the run's
//! figures, its summary and the command that reproduces it, on one
//! self-contained page (`closed_loop::report`).

use std::path::Path;

use closed_loop::design_file::{edge_pairs as pairs, network_layout};
use closed_loop::netplot::{network_svg, NetworkView};
use closed_loop::report::{summary_rows, Figure, Report};

use super::output::Staging;
use super::CliError;

/// This process's command line, quoted for a POSIX shell.
pub fn command_line() -> String {
    let quote = |a: String| {
        if !a.is_empty()
            && a.chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_./=:@,+".contains(c))
        {
            a
        } else {
            format!("'{}'", a.replace('\'', "'\\''"))
        }
    };
    std::iter::once("cbdo".to_string())
        .chain(std::env::args().skip(1).map(quote))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The networks and the cover sets as a report figure (none beyond
/// [`super::draw::DRAW_WHOLE_MAX`] nodes: unreadable, and slow to lay out),
/// the nodes at `positions` if given (one per node), else laid out here.
pub fn network_figure(
    nodes: usize,
    physical: &[(u32, u32)],
    comm: &[(u32, u32)],
    sets: &[Vec<u32>],
    positions: Option<&[(f64, f64)]>,
) -> Option<Figure> {
    if nodes > super::draw::DRAW_WHOLE_MAX {
        return None;
    }
    let pos = match positions.filter(|p| p.len() == nodes) {
        Some(p) => p.to_vec(),
        None => network_layout(nodes, physical, comm)?,
    };
    let (physical, comm) = (&pairs(physical)[..], &pairs(comm)[..]);
    let shown = vec![true; nodes];
    let all: Vec<(usize, &[u32])> = sets.iter().enumerate().map(|(k, s)| (k, &s[..])).collect();
    let view = NetworkView {
        positions: &pos,
        shown: &shown,
        physical,
        comm,
        sets: &all,
        agent: None,
        title: format!("{nodes} nodes, {} cover sets", sets.len()),
    };
    Some(Figure {
        caption: "The physical and communication networks and the cover sets".into(),
        mime: "image/svg+xml",
        bytes: network_svg(&view).into_bytes(),
    })
}

/// Writes `DIR/report.html` with `figures` first (the staged files among
/// `staged`, then `extra`), then `summary`'s rows and the command line.
pub fn write(
    files: &mut Staging,
    dir: &Path,
    title: String,
    summary: &serde_json::Value,
    extra: Vec<Figure>,
    staged: &[(&str, &Path)],
) -> Result<(), CliError> {
    let mut figures = extra;
    for (caption, path) in staged {
        let Some(bytes) = files.staged_bytes(path) else {
            continue;
        };
        let mime = if path.extension().is_some_and(|e| e == "svg") {
            "image/svg+xml"
        } else {
            "image/png"
        };
        figures.push(Figure {
            caption: caption.to_string(),
            mime,
            bytes,
        });
    }
    let report = Report {
        title,
        command: command_line(),
        summary: summary_rows(summary),
        figures,
    };
    files.write(dir.join("report.html"), report.html())
}
