//! Plots (SVG, and PNG for previews) with plotters. Text is laid out with
//! the DejaVu Sans font shipped in `assets/` (registered from bytes, so no
//! system font is needed).

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

static FONT: Once = Once::new();

pub(crate) fn register_font() {
    FONT.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../assets/DejaVuSans.ttf");
        // the font is shipped with the crate: failing to parse it is a build defect
        if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_err() {
            unreachable!("the font shipped in assets/ parses");
        }
    });
}

/// A plotting error (file or drawing).
#[derive(Debug, thiserror::Error)]
#[error("{path}: could not draw the plot: {message}")]
pub struct PlotError {
    /// The output file.
    pub path: String,
    /// What failed.
    pub message: String,
}

fn perr(path: &Path, e: impl std::fmt::Display) -> PlotError {
    PlotError {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Something that draws on any backend.
trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Draws `fig` into `path` (SVG if it ends in `.svg`, else PNG).
fn render(path: &Path, size: (u32, u32), fig: &impl Figure) -> Result<(), PlotError> {
    register_font();
    if path.extension().is_some_and(|e| e == "svg") {
        let root = SVGBackend::new(path, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| perr(path, e))?;
        fig.draw(&root).map_err(|e| perr(path, e))?;
        root.present().map_err(|e| perr(path, e))
    } else {
        let root = BitMapBackend::new(path, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| perr(path, e))?;
        fig.draw(&root).map_err(|e| perr(path, e))?;
        root.present().map_err(|e| perr(path, e))
    }
}

struct Traj<'a, 'b>(&'a [TrajectoryPanel<'b>], &'a [(usize, String)], f64);
impl Figure for Traj<'_, '_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        trajectories_draw(root, self.0, self.1, self.2)
    }
}
struct Perf<'a>(&'a [f64], &'a [f64], &'a [f64], &'a [f64], &'a str);
impl Figure for Perf<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        performance_draw(root, self.0, self.1, self.2, self.3, self.4)
    }
}
struct Dims<'a>(&'a [(String, Vec<usize>)], &'a str);
impl Figure for Dims<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        dimensions_draw(root, self.0, self.1)
    }
}

/// Trajectories of one run for the closed-loop figure (`x_r` empty: the
/// centralized law alone, drawn solid).
#[derive(Debug, Clone)]
pub struct TrajectoryPanel<'a> {
    /// Panel title.
    pub title: String,
    /// Sample times of the distributed run.
    pub t_r: &'a [f64],
    /// Plant samples of the distributed run (`nN` each).
    pub x_r: &'a [Vec<f64>],
    /// Sample times of the centralized run.
    pub t_c: &'a [f64],
    /// Plant samples of the centralized run.
    pub x_c: &'a [Vec<f64>],
}

/// A linear axis's tick label: as many decimals as ticks about `span / 8`
/// apart need, and no sign on a zero (plotters' default prints a tick that
/// lands a rounding error below zero as `-0.0`).
fn tick(v: f64, span: f64) -> String {
    // spans below 1e-3 or from 1e6 up: scientific notation with the digits
    // the span needs (fixed notation would print 0.000000000 for ticks
    // 1e-10 apart, or 8-digit numbers)
    if span.is_finite() && span > 0.0 && !(1e-3..1e6).contains(&span) {
        if v == 0.0 || v.abs() < 1e-6 * span {
            return "0".into();
        }
        // mantissa digits: from the value's leading digit down to the step's
        let digits =
            (v.abs().log10().floor() - (span / 8.0).log10().floor()).clamp(0.0, 6.0) as usize;
        return format!("{v:.digits$e}");
    }
    let decimals = if span.is_finite() && span > 0.0 {
        (-(span / 8.0).log10().floor()).clamp(0.0, 9.0) as usize
    } else {
        2
    };
    let s = format!("{v:.decimals$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.bytes().all(|b| b == b'0' || b == b'.') => rest.to_string(),
        _ => s,
    }
}

/// The label of a tick at `10^e` on a logarithmic axis: `1e-12` at whole
/// decades, the value with one digit between them.
fn decade(e: f64) -> String {
    if (e - e.round()).abs() < 1e-9 {
        format!("1e{}", e.round() as i64)
    } else {
        format!("{:.0e}", 10f64.powf(e))
    }
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// The legend box of every plot: white, framed, at `position`.
fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    font_size: u32,
    position: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", font_size))
        .position(position)
        .draw()
        .map_err(|e| e.to_string())
}

/// A legend swatch 18 px wide: solid, dashed, or solid then dashed (one
/// entry for a component drawn both ways).
#[derive(Clone, Copy)]
enum Swatch {
    Solid,
    Dashed,
    SolidThenDashed,
}

/// The legend element of a swatch at `(x, y)`: three segments (some
/// empty), so that every kind has one type.
fn swatch<'a, DB: DrawingBackend + 'a>(
    kind: Swatch,
    style: ShapeStyle,
    (x, y): (i32, i32),
) -> impl IntoDynElement<'a, DB, (i32, i32)> {
    let s = match kind {
        Swatch::Solid => [(0, 18), (18, 18), (18, 18)],
        Swatch::Dashed => [(0, 5), (8, 13), (16, 18)],
        Swatch::SolidThenDashed => [(0, 9), (12, 14), (17, 18)],
    };
    let seg = |(a, b): (i32, i32)| PathElement::new(vec![(a, 0), (b, 0)], style);
    EmptyElement::at((x, y)) + seg(s[0]) + seg(s[1]) + seg(s[2])
}

/// The corner whose legend box (`entries` lines of `font` px, `chars`
/// characters wide, on a plotting area of `size` px) covers the fewest of
/// the points, given as fractions of the axes (0 at the left and bottom).
fn quiet_corner(
    points: impl Iterator<Item = (f64, f64)>,
    entries: usize,
    chars: usize,
    font: u32,
    size: (u32, u32),
) -> SeriesLabelPosition {
    let w = ((chars as f64 * 0.55 + 4.0) * font as f64 + 30.0) / size.0.max(1) as f64;
    let h = (entries as f64 * (font as f64 * 1.5) + 10.0) / size.1.max(1) as f64;
    let mut counts = [0usize; 4]; // upper right, upper left, lower right, lower left
    for (x, y) in points {
        let (right, left) = (x >= 1.0 - w, x <= w);
        let (top, bottom) = (y >= 1.0 - h, y <= h);
        counts[0] += usize::from(right && top);
        counts[1] += usize::from(left && top);
        counts[2] += usize::from(right && bottom);
        counts[3] += usize::from(left && bottom);
    }
    let best = (0..4).min_by_key(|&k| (counts[k], k)).unwrap_or(0);
    [
        SeriesLabelPosition::UpperRight,
        SeriesLabelPosition::UpperLeft,
        SeriesLabelPosition::LowerRight,
        SeriesLabelPosition::LowerLeft,
    ][best]
        .clone()
}

/// The points of a long series reduced to, per horizontal pixel, the first,
/// the lowest, the highest and the last: the drawn line is the same (peaks
/// stay where they are) and the file stays small.
fn envelope(
    points: impl Iterator<Item = (f64, f64)>,
    x0: f64,
    x1: f64,
    pixels: usize,
) -> Vec<(f64, f64)> {
    let all: Vec<(f64, f64)> = points.collect();
    if all.len() <= 4 * pixels || x1.partial_cmp(&x0) != Some(std::cmp::Ordering::Greater) {
        return all;
    }
    let mut out = Vec::with_capacity(4 * pixels);
    let bucket = |x: f64| (((x - x0) / (x1 - x0)) * pixels as f64).floor() as i64;
    let mut k = 0;
    while k < all.len() {
        let b = bucket(all[k].0);
        let mut end = k;
        while end + 1 < all.len() && bucket(all[end + 1].0) == b {
            end += 1;
        }
        let lo = (k..=end)
            .min_by(|&i, &j| all[i].1.total_cmp(&all[j].1))
            .unwrap_or(k);
        let hi = (k..=end)
            .max_by(|&i, &j| all[i].1.total_cmp(&all[j].1))
            .unwrap_or(k);
        let mut keep = vec![k, lo, hi, end];
        keep.sort_unstable();
        keep.dedup();
        out.extend(keep.into_iter().map(|i| all[i]));
        k = end + 1;
    }
    out
}

fn trajectories_draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    panels: &[TrajectoryPanel<'_>],
    components: &[(usize, String)],
    t_end: f64,
) -> Result<(), String> {
    let areas = root.split_evenly((panels.len(), 1));
    for (area, p) in areas.iter().zip(panels) {
        let vals = p
            .x_r
            .iter()
            .chain(p.x_c)
            .flat_map(|x| components.iter().map(move |(c, _)| x[*c]));
        let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
        let (lo, hi) = if lo.is_finite() && hi > lo {
            (lo, hi)
        } else {
            (-1.0, 1.0)
        };
        let pad = 0.05 * (hi - lo);
        let mut chart = ChartBuilder::on(area)
            .caption(&p.title, ("sans-serif", 18))
            .margin(8)
            .margin_right(20)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))
            .map_err(|e| e.to_string())?;
        let y_span = hi - lo + 2.0 * pad;
        chart
            .configure_mesh()
            .x_desc("time t [s]")
            .y_desc("state")
            .x_label_formatter(&|x| tick(*x, t_end))
            .y_label_formatter(&|y| tick(*y, y_span))
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(|e| e.to_string())?;
        // long series drawn through their per-pixel envelope (peaks kept);
        // one legend entry per component, its swatch solid then dashed
        let pixels = area.dim_in_pixel().0 as usize;
        let (y_lo, y_hi) = (lo - pad, hi + pad);
        let mut drawn: Vec<(f64, f64)> = Vec::new();
        for (k, (c, name)) in components.iter().enumerate() {
            let col = PALETTE[k % PALETTE.len()];
            let xc = envelope(
                p.t_c.iter().zip(p.x_c).map(|(&t, x)| (t, x[*c])),
                0.0,
                t_end,
                pixels,
            );
            let xr = envelope(
                p.t_r.iter().zip(p.x_r).map(|(&t, x)| (t, x[*c])),
                0.0,
                t_end,
                pixels,
            );
            drawn.extend(xc.iter().chain(&xr).copied());
            let style = col.stroke_width(2);
            if p.x_r.is_empty() {
                // a panel of the centralized law alone, drawn solid
                chart
                    .draw_series(LineSeries::new(xc, style))
                    .map_err(|e| e.to_string())?
                    .label(name.as_str())
                    .legend(move |c| swatch(Swatch::Solid, style, c));
                continue;
            }
            chart
                .draw_series(LineSeries::new(xc, col.mix(0.5).stroke_width(2)))
                .map_err(|e| e.to_string())?;
            chart
                .draw_series(DashedLineSeries::new(xr, 6, 4, style))
                .map_err(|e| e.to_string())?
                .label(name.as_str())
                .legend(move |c| swatch(Swatch::SolidThenDashed, style, c));
        }
        let chars = components.iter().map(|(_, n)| n.len()).max().unwrap_or(4);
        let size = area.dim_in_pixel();
        let frac = drawn
            .into_iter()
            .map(|(t, v)| (t / t_end, (v - y_lo) / (y_hi - y_lo)));
        let corner = quiet_corner(
            frac,
            components.len(),
            chars,
            12,
            (size.0 - 80, size.1 - 70),
        );
        legend(&mut chart, 12, corner)?;
    }
    Ok(())
}

/// The paper's closed-loop figure: one panel per run, the chosen state
/// components of `x_c` (solid, light) and `x_r` (dashed).
///
/// # Errors
/// [`PlotError`] if the file cannot be written.
pub fn trajectories(
    path: &Path,
    panels: &[TrajectoryPanel<'_>],
    components: &[(usize, String)],
    t_end: f64,
) -> Result<(), PlotError> {
    let h = 300 * panels.len() as u32;
    render(path, (1000, h.max(450)), &Traj(panels, components, t_end))
}

fn performance_draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    thetas: &[f64],
    mean: &[f64],
    min: &[f64],
    max: &[f64],
    title: &str,
) -> Result<(), String> {
    let lo = min
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::min);
    let hi = max
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    let pad = 0.08 * (hi - lo).max(1e-12);
    let x_hi = thetas.iter().copied().fold(1.0, f64::max) + 1.0;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..x_hi, (lo - pad)..(hi + pad))
        .map_err(|e| e.to_string())?;
    let y_span = hi - lo + 2.0 * pad;
    chart
        .configure_mesh()
        .x_desc("observer gain theta")
        .y_desc("I_xr - I_xc  [state^2 s]")
        .x_label_formatter(&|x| tick(*x, x_hi))
        .y_label_formatter(&|y| tick(*y, y_span))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| e.to_string())?;
    let band: Vec<(f64, f64)> = thetas
        .iter()
        .zip(max)
        .map(|(&t, &v)| (t, v))
        .chain(thetas.iter().zip(min).rev().map(|(&t, &v)| (t, v)))
        .collect();
    chart
        .draw_series(std::iter::once(Polygon::new(
            band,
            PALETTE[0].mix(0.2).filled(),
        )))
        .map_err(|e| e.to_string())?
        .label("min-max over initial states")
        .legend(|(x, y)| {
            Rectangle::new([(x, y - 5), (x + 18, y + 5)], PALETTE[0].mix(0.2).filled())
        });
    chart
        .draw_series(LineSeries::new(
            thetas.iter().zip(mean).map(|(&t, &v)| (t, v)),
            PALETTE[0].stroke_width(3),
        ))
        .map_err(|e| e.to_string())?
        .label("mean")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], PALETTE[0].stroke_width(3)));
    chart
        .draw_series(
            thetas
                .iter()
                .zip(mean)
                .map(|(&t, &v)| Circle::new((t, v), 4, PALETTE[0].filled())),
        )
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(LineSeries::new([(0.0, 0.0), (x_hi, 0.0)], BLACK.mix(0.4)))
        .map_err(|e| e.to_string())?;
    legend(&mut chart, 14, SeriesLabelPosition::MiddleRight)?;
    Ok(())
}

/// The paper's performance figure: `I_xr - I_xc` against `theta`, mean
/// with the min–max band.
///
/// # Errors
/// [`PlotError`] if the file cannot be written.
pub fn performance(
    path: &Path,
    thetas: &[f64],
    mean: &[f64],
    min: &[f64],
    max: &[f64],
    title: &str,
) -> Result<(), PlotError> {
    render(path, (900, 560), &Perf(thetas, mean, min, max, title))
}

fn dimensions_draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    series: &[(String, Vec<usize>)],
    title: &str,
) -> Result<(), String> {
    let nodes = series.iter().map(|s| s.1.len()).max().unwrap_or(0);
    // room above the bars for the legend (about 20 px per entry of a plot
    // area of about 460 px), so that it hides no bar
    let legend_share = ((20 * series.len() + 24) as f64 / 460.0).min(0.6);
    let top = series
        .iter()
        .flat_map(|s| s.1.iter().copied())
        .max()
        .unwrap_or(1) as f64
        * 1.05
        / (1.0 - legend_share);
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..(nodes as f64 - 0.5), 0.0..top)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("agent i")
        .y_desc("observer dimension n D(P_i)  [states]")
        .x_label_formatter(&|x| format!("{:.0}", x))
        .y_label_formatter(&|y| format!("{:.0}", y))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| e.to_string())?;
    let k = series.len().max(1) as f64;
    let w = 0.8 / k;
    for (s_idx, (name, vals)) in series.iter().enumerate() {
        let col = PALETTE[s_idx % PALETTE.len()];
        let off = -0.4 + w * s_idx as f64;
        chart
            .draw_series(vals.iter().enumerate().map(|(i, &v)| {
                let x0 = i as f64 + off;
                Rectangle::new([(x0, 0.0), (x0 + w, v as f64)], col.filled())
            }))
            .map_err(|e| e.to_string())?
            .label(name.as_str())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 18, y + 5)], col.filled()));
    }
    legend(&mut chart, 14, SeriesLabelPosition::UpperRight)?;
    Ok(())
}

fn dimension_summary_draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    series: &[(String, [f64; 3])],
    title: &str,
) -> Result<(), String> {
    let top = series.iter().flat_map(|s| s.1).fold(1.0f64, f64::max) * 1.3;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..2.5, 0.0..top)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(3)
        .x_label_formatter(&|x: &f64| match x.round() as i64 {
            0 => "max".into(),
            1 => "mean".into(),
            2 => "min".into(),
            _ => String::new(),
        })
        .y_desc("observer dimension per agent n D(P_i)  [states]")
        .y_label_formatter(&|y| format!("{:.0}", y))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| e.to_string())?;
    let w = 0.8 / series.len().max(1) as f64;
    for (k, (name, vals)) in series.iter().enumerate() {
        let col = PALETTE[k % PALETTE.len()];
        let off = -0.4 + w * k as f64;
        chart
            .draw_series(vals.iter().enumerate().map(|(i, &v)| {
                let x0 = i as f64 + off;
                Rectangle::new([(x0, 0.0), (x0 + 0.95 * w, v)], col.filled())
            }))
            .map_err(|e| e.to_string())?
            .label(name.as_str())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 18, y + 5)], col.filled()));
        chart
            .draw_series(vals.iter().enumerate().map(|(i, &v)| {
                let label = if (v - v.round()).abs() < 1e-9 {
                    format!("{v:.0}")
                } else {
                    format!("{v:.2}")
                };
                Text::new(label, (i as f64 + off, v + 0.02 * top), ("sans-serif", 12))
            }))
            .map_err(|e| e.to_string())?;
    }
    legend(&mut chart, 14, SeriesLabelPosition::UpperRight)?;
    Ok(())
}

struct DimSummary<'a>(&'a [(String, [f64; 3])], &'a str);
impl Figure for DimSummary<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        dimension_summary_draw(root, self.0, self.1)
    }
}

/// The paper's dimension figure: max, mean and min observer dimension per
/// agent, one bar of each per series (traditional, before merging, after
/// merging), values written above the bars.
///
/// # Errors
/// [`PlotError`] if the file cannot be written.
pub fn dimension_summary(
    path: &Path,
    series: &[(String, [f64; 3])],
    title: &str,
) -> Result<(), PlotError> {
    render(path, (900, 520), &DimSummary(series, title))
}

/// The paper's bar chart: per-agent observer dimension for each series
/// (e.g. traditional, after phase 1, after merging).
///
/// # Errors
/// [`PlotError`] if the file cannot be written.
pub fn dimensions(
    path: &Path,
    series: &[(String, Vec<usize>)],
    title: &str,
) -> Result<(), PlotError> {
    render(path, (1100, 520), &Dims(series, title))
}

/// One curve of a [`lines`] plot.
#[derive(Debug, Clone)]
pub struct Curve {
    /// Legend entry.
    pub label: String,
    /// The points `(x, y)`.
    pub points: Vec<(f64, f64)>,
    /// Drawn dashed (e.g. a bound rather than a measurement).
    pub dashed: bool,
}

impl Curve {
    /// A solid curve through `(x_k, y_k)`, e.g. a series sampled in time.
    pub fn solid(label: impl Into<String>, x: &[f64], y: &[f64]) -> Self {
        Curve {
            label: label.into(),
            points: x.iter().copied().zip(y.iter().copied()).collect(),
            dashed: false,
        }
    }
}

struct Lines<'a>(&'a [Curve], &'a str, &'a str, &'a str);
impl Figure for Lines<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        lines_draw(root, self.0, self.1, self.2, self.3)
    }
}

fn lines_draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    curves: &[Curve],
    title: &str,
    x_desc: &str,
    y_desc: &str,
) -> Result<(), String> {
    let pts = || curves.iter().flat_map(|c| c.points.iter().copied());
    let (x0, x1) = pts().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (x, _)| {
        (a.min(x), b.max(x))
    });
    let y1 = pts().fold(0.0f64, |a, (_, y)| a.max(y)) * 1.1;
    if !(x0.is_finite() && x1.is_finite() && y1.is_finite()) {
        return Err("no finite points to plot".into());
    }
    let pad = 0.03 * (x1 - x0).max(1e-9);
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(70)
        .build_cartesian_2d((x0 - pad)..(x1 + pad), 0.0..y1.max(1e-9))
        .map_err(|e| e.to_string())?;
    let (x_span, y_span) = (x1 - x0 + 2.0 * pad, y1.max(1e-9));
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&|x| tick(*x, x_span))
        .y_label_formatter(&|y| tick(*y, y_span))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| e.to_string())?;
    for (k, c) in curves.iter().enumerate() {
        let col = PALETTE[k % PALETTE.len()];
        let style = col.stroke_width(2);
        if c.dashed {
            chart
                .draw_series(DashedLineSeries::new(c.points.iter().copied(), 8, 5, style))
                .map_err(|e| e.to_string())?
                .label(c.label.as_str())
                .legend(move |p| swatch(Swatch::Dashed, style, p));
        } else {
            chart
                .draw_series(LineSeries::new(c.points.iter().copied(), style))
                .map_err(|e| e.to_string())?
                .label(c.label.as_str())
                .legend(move |p| swatch(Swatch::Solid, style, p));
            chart
                .draw_series(c.points.iter().map(|&p| Circle::new(p, 3, col.filled())))
                .map_err(|e| e.to_string())?;
        }
    }
    let (xl, xh) = (x0 - pad, x1 + pad);
    let frac = pts().map(|(x, y)| ((x - xl) / (xh - xl), y / y1.max(1e-9)));
    let chars = curves.iter().map(|c| c.label.len()).max().unwrap_or(4);
    let size = root.dim_in_pixel();
    let corner = quiet_corner(frac, curves.len(), chars, 14, (size.0 - 100, size.1 - 100));
    legend(&mut chart, 14, corner)?;
    Ok(())
}

/// A line plot of several curves (solid with markers, or dashed).
///
/// # Errors
/// [`PlotError`] if the file cannot be written or there is nothing finite
/// to plot.
pub fn lines(
    path: &Path,
    curves: &[Curve],
    title: &str,
    x_desc: &str,
    y_desc: &str,
) -> Result<(), PlotError> {
    render(path, (900, 560), &Lines(curves, title, x_desc, y_desc))
}

struct LogLines<'a>(&'a [Curve], &'a str, &'a str, &'a str);
impl Figure for LogLines<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        log_lines_draw(root, self.0, self.1, self.2, self.3)
    }
}

/// Values below this are drawn at it (a log axis has no zero).
const LOG_FLOOR: f64 = 1e-20;

fn log_lines_draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    curves: &[Curve],
    title: &str,
    x_desc: &str,
    y_desc: &str,
) -> Result<(), String> {
    let pts = || {
        curves
            .iter()
            .flat_map(|c| c.points.iter().copied())
            .filter(|(x, y)| x.is_finite() && y.is_finite())
    };
    let (x0, x1) = pts().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (x, _)| {
        (a.min(x), b.max(x))
    });
    let (y0, y1) = pts().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (_, y)| {
        let y = y.max(LOG_FLOOR);
        (a.min(y), b.max(y))
    });
    if !(x0.is_finite() && x1.is_finite() && y0.is_finite() && y1.is_finite()) {
        return Err("no finite points to plot".into());
    }
    // the axis is linear in log10 of the value: plotters' logarithmic axis
    // drops every tick below f64::EPSILON (it takes them for its zero),
    // and observer errors fall to 1e-19
    let (e0, e1) = ((y0 / 3.0).log10(), (y1 * 3.0).max(y0 * 10.0).log10());
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(80)
        .build_cartesian_2d(x0..x1.max(x0 + 1e-9), e0..e1)
        .map_err(|e| e.to_string())?;
    let x_span = x1.max(x0 + 1e-9) - x0;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&|x| tick(*x, x_span))
        .y_labels(((e1 - e0).ceil() as usize + 1).clamp(2, 30))
        .y_label_formatter(&|e| decade(*e))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| e.to_string())?;
    for (k, c) in curves.iter().enumerate() {
        let col = PALETTE[k % PALETTE.len()];
        let style = col.stroke_width(2);
        let points = c
            .points
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|&(x, y)| (x, y.max(LOG_FLOOR).log10()));
        let pixels = root.dim_in_pixel().0 as usize;
        let points = envelope(points, x0, x1.max(x0 + 1e-9), pixels);
        if c.dashed {
            chart
                .draw_series(DashedLineSeries::new(points, 8, 5, style))
                .map_err(|e| e.to_string())?
                .label(c.label.as_str())
                .legend(move |p| swatch(Swatch::Dashed, style, p));
        } else {
            chart
                .draw_series(LineSeries::new(points, style))
                .map_err(|e| e.to_string())?
                .label(c.label.as_str())
                .legend(move |p| swatch(Swatch::Solid, style, p));
        }
    }
    let xh = x1.max(x0 + 1e-9);
    let frac = pts().map(|(x, y)| {
        (
            (x - x0) / (xh - x0),
            (y.max(LOG_FLOOR).log10() - e0) / (e1 - e0),
        )
    });
    let chars = curves.iter().map(|c| c.label.len()).max().unwrap_or(4);
    let size = root.dim_in_pixel();
    let corner = quiet_corner(frac, curves.len(), chars, 14, (size.0 - 100, size.1 - 100));
    legend(&mut chart, 14, corner)?;
    Ok(())
}

/// Curves on a logarithmic y axis, e.g. an error decaying over orders of
/// magnitude; values below 1e-20 (and exact zeros) are drawn at 1e-20.
///
/// # Errors
/// [`PlotError`] if the file cannot be written or there is nothing finite
/// to plot.
pub fn log_lines(
    path: &Path,
    curves: &[Curve],
    title: &str,
    x_desc: &str,
    y_desc: &str,
) -> Result<(), PlotError> {
    render(path, (900, 560), &LogLines(curves, title, x_desc, y_desc))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_fit_the_span_and_never_read_minus_zero() {
        assert_eq!(tick(10.0, 10.0), "10");
        assert_eq!(tick(2.0, 16.0), "2");
        assert_eq!(tick(0.8, 2.1), "0.8");
        assert_eq!(tick(-1e-17, 2.1), "0.0");
        assert_eq!(tick(-0.0, 10.0), "0");
        assert_eq!(tick(-0.2, 2.1), "-0.2");
        assert_eq!(tick(0.004, 0.02), "0.004");
        assert_eq!(tick(1.5, f64::NAN), "1.50");
        assert_eq!(decade(-18.0), "1e-18");
        assert_eq!(decade(2.0 + 1e-12), "1e2");
        assert_eq!(decade(-0.5), "3e-1");
        // spans outside [1e-3, 1e6): scientific, never a column of zeros
        assert_eq!(tick(3e-10, 1e-9), "3e-10");
        assert_eq!(tick(0.0, 1e-9), "0");
        assert_eq!(tick(2.5e7, 4e7), "2.5e7");
        assert_ne!(tick(1e-10, 1e-9), tick(2e-10, 1e-9));
    }

    #[test]
    fn envelope_keeps_the_peak_and_shrinks_long_series() {
        // a narrow spike between samples of a smooth curve
        let pts: Vec<(f64, f64)> = (0..100_001)
            .map(|k| {
                let t = k as f64 * 1e-4;
                (
                    t,
                    if (t - 3.21).abs() < 2e-4 {
                        -0.65
                    } else {
                        (t).sin() * 0.1
                    },
                )
            })
            .collect();
        let e = envelope(pts.iter().copied(), 0.0, 10.0, 1000);
        assert!(e.len() <= 4 * 1000 + 4, "{}", e.len());
        let lo = e.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        assert!((lo + 0.65).abs() < 1e-15, "{lo}");
        assert!(e.windows(2).all(|w| w[0].0 <= w[1].0));
        // short series are left alone
        assert_eq!(
            envelope(pts[..100].iter().copied(), 0.0, 10.0, 1000).len(),
            100
        );
    }

    #[test]
    fn the_legend_goes_where_the_data_is_not() {
        // a decay from the upper left: the upper right is free
        let decay = (0..200).map(|k| (k as f64 / 200.0, (-(k as f64) / 20.0).exp()));
        assert_eq!(
            format!("{:?}", quiet_corner(decay, 3, 10, 12, (900, 400))),
            format!("{:?}", SeriesLabelPosition::UpperRight)
        );
        // data filling the top: a lower corner
        let top = (0..200).map(|k| (k as f64 / 200.0, 0.95));
        let c = format!("{:?}", quiet_corner(top, 3, 10, 12, (900, 400)));
        assert!(c.contains("Lower"), "{c}");
    }

    #[test]
    fn line_plot_has_its_labels_and_refuses_nothing_to_draw() {
        let dir = std::env::temp_dir().join(format!("cbdo-lines-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("l.svg");
        let curves = vec![
            Curve {
                label: "measured".into(),
                points: vec![(0.5, 30.0), (1.0, 12.0)],
                dashed: false,
            },
            Curve {
                label: "bound".into(),
                points: vec![(0.5, 10.0), (1.0, 8.0)],
                dashed: true,
            },
        ];
        lines(&path, &curves, "mean dimension", "S_pc", "states").unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        for text in ["mean dimension", "S_pc", "states", "measured", "bound"] {
            assert!(svg.contains(text), "{text} missing");
        }
        assert!(lines(&dir.join("e.svg"), &[], "t", "x", "y").is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn log_plot_spans_orders_of_magnitude_and_keeps_its_labels() {
        let dir = std::env::temp_dir().join(format!("cbdo-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("log.svg");
        let curves = vec![Curve {
            label: "theta = 15".into(),
            points: (0..=10)
                .map(|k| (k as f64, 10f64.powi(-2 * k)))
                .chain([(11.0, 0.0)])
                .collect(),
            dashed: false,
        }];
        log_lines(&path, &curves, "observer error", "time t [s]", "error norm").unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        for text in [
            "observer error",
            "time t [s]",
            "error norm",
            "theta = 15",
            "1e-10",
        ] {
            assert!(svg.contains(text), "{text} missing");
        }
        // every decade down to the smallest value is labelled, also below
        // f64::EPSILON (the exact zero is drawn at 1e-20)
        for e in (-20..=0).step_by(2) {
            assert!(svg.contains(&format!("\n1e{e}\n")), "1e{e} missing");
        }
        assert!(log_lines(&dir.join("e.svg"), &[], "t", "x", "y").is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
