//! Drawings of the two networks and the cover sets on one layout.
//!
//! The drawing is a list of tagged primitives (hulls of the cover sets,
//! edges, nodes, labels, the legend), made once and written either as SVG
//! by hand, where every primitive carries its class (`set`, `edge
//! shared|physical|comm`, `node`, `legend`) and id (`data-set`,
//! `data-node`) so that tests and stylesheets can find them, or as PNG
//! through plotters.

use std::fmt::Write as _;
use std::path::Path;

use plotters::prelude::*;

use crate::plot::PlotError;

/// What to draw.
#[derive(Debug, Clone)]
pub struct NetworkView<'a> {
    /// Node positions in the unit square (from [`cover_graph::layout`]).
    pub positions: &'a [(f64, f64)],
    /// Which nodes are drawn (the others, and their edges, are left out).
    pub shown: &'a [bool],
    /// Physical edges, each pair once (`u < v`).
    pub physical: &'a [(u32, u32)],
    /// Communication edges, each pair once (`u < v`).
    pub comm: &'a [(u32, u32)],
    /// The cover sets drawn as hulls, with their indices in the cover.
    pub sets: &'a [(usize, &'a [u32])],
    /// The agent of an agent view, and its physical neighbours.
    pub agent: Option<(u32, &'a [u32])>,
    /// The title.
    pub title: String,
}

const WIDTH: f64 = 1200.0;
const HEIGHT: f64 = 1000.0;
const TOP: f64 = 50.0;
const MARGIN: f64 = 30.0;

const SET_COLORS: [(u8, u8, u8); 8] = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (23, 190, 207),
];
const SHARED: (u8, u8, u8) = (70, 70, 70);
const PHYSICAL: (u8, u8, u8) = (31, 119, 180);
const COMM: (u8, u8, u8) = (230, 120, 20);
const AGENT: (u8, u8, u8) = (214, 39, 40);

/// One primitive of the drawing.
#[derive(Debug, Clone, PartialEq)]
enum Shape {
    Polygon {
        class: String,
        points: Vec<(f64, f64)>,
        fill: (u8, u8, u8),
        opacity: f64,
    },
    Line {
        class: String,
        a: (f64, f64),
        b: (f64, f64),
        color: (u8, u8, u8),
        width: f64,
        dashed: bool,
    },
    Circle {
        class: String,
        c: (f64, f64),
        r: f64,
        fill: (u8, u8, u8),
        stroke: (u8, u8, u8),
    },
    Text {
        class: String,
        at: (f64, f64),
        size: f64,
        text: String,
    },
}

/// Andrew's monotone chain: the convex hull, counter-clockwise.
fn convex_hull(mut p: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    p.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut h: Vec<(f64, f64)> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = h.len();
        let it: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in it {
            while h.len() >= start + 2 && cross(h[h.len() - 2], h[h.len() - 1], q) <= 0.0 {
                h.pop();
            }
            h.push(q);
        }
        h.pop();
    }
    h
}

/// The drawing's pixel position of a layout position.
fn to_px(p: (f64, f64)) -> (f64, f64) {
    let w = WIDTH - 2.0 * MARGIN - 330.0; // the legend's column on the right
    let h = HEIGHT - TOP - MARGIN;
    let s = w.min(h);
    (MARGIN + p.0 * s, TOP + p.1 * s)
}

fn shapes(v: &NetworkView<'_>) -> Vec<Shape> {
    let shown_count = v.shown.iter().filter(|&&s| s).count().max(1);
    let r = (420.0 / (shown_count as f64).sqrt()).clamp(2.0, 9.0);
    let px: Vec<(f64, f64)> = v.positions.iter().map(|&p| to_px(p)).collect();
    let mut out = Vec::new();
    for &(index, set) in v.sets {
        // the hull of small octagons around the members: a proper polygon
        // even for sets of one or two nodes
        let pad = 2.2 * r;
        let pts: Vec<(f64, f64)> = set
            .iter()
            .filter(|&&i| v.shown.get(i as usize).copied().unwrap_or(false))
            .flat_map(|&i| {
                let c = px[i as usize];
                (0..8).map(move |k| {
                    let a = k as f64 * std::f64::consts::FRAC_PI_4;
                    (c.0 + pad * a.cos(), c.1 + pad * a.sin())
                })
            })
            .collect();
        out.push(Shape::Polygon {
            class: format!("set\" data-set=\"{index}"),
            points: convex_hull(pts),
            fill: SET_COLORS[index % SET_COLORS.len()],
            opacity: if v.sets.len() > 40 { 0.08 } else { 0.18 },
        });
    }
    edges(v, &px, r, &mut out);
    nodes(v, &px, r, shown_count, &mut out);
    legend(v, &mut out);
    out.push(Shape::Text {
        class: "title".into(),
        at: (MARGIN, 30.0),
        size: 20.0,
        text: v.title.clone(),
    });
    out
}

fn edges(v: &NetworkView<'_>, px: &[(f64, f64)], r: f64, out: &mut Vec<Shape>) {
    let shown = |u: u32| v.shown.get(u as usize).copied().unwrap_or(false);
    let comm: std::collections::HashSet<(u32, u32)> = v.comm.iter().copied().collect();
    let phys: std::collections::HashSet<(u32, u32)> = v.physical.iter().copied().collect();
    let w = (r / 3.0).clamp(0.8, 2.5);
    for &(a, b) in v.physical {
        if shown(a) && shown(b) {
            let both = comm.contains(&(a, b));
            out.push(Shape::Line {
                class: if both { "edge shared" } else { "edge physical" }.into(),
                a: px[a as usize],
                b: px[b as usize],
                color: if both { SHARED } else { PHYSICAL },
                width: if both { 1.4 * w } else { w },
                dashed: false,
            });
        }
    }
    for &(a, b) in v.comm {
        if shown(a) && shown(b) && !phys.contains(&(a, b)) {
            out.push(Shape::Line {
                class: "edge comm".into(),
                a: px[a as usize],
                b: px[b as usize],
                color: COMM,
                width: w,
                dashed: true,
            });
        }
    }
}

fn nodes(v: &NetworkView<'_>, px: &[(f64, f64)], r: f64, shown: usize, out: &mut Vec<Shape>) {
    let (agent, neighbours) = v.agent.map_or((None, &[][..]), |(a, n)| (Some(a), n));
    for (i, &c) in px.iter().enumerate() {
        if !v.shown[i] {
            continue;
        }
        let i32_ = i as u32;
        let (fill, stroke, rr) = if Some(i32_) == agent {
            (AGENT, (0, 0, 0), 1.6 * r)
        } else if neighbours.contains(&i32_) {
            ((40, 40, 40), (0, 0, 0), r)
        } else {
            ((255, 255, 255), (0, 0, 0), r)
        };
        out.push(Shape::Circle {
            class: format!("node\" data-node=\"{i}"),
            c,
            r: rr,
            fill,
            stroke,
        });
        if shown <= 80 {
            out.push(Shape::Text {
                class: "label".into(),
                at: (c.0 + rr + 1.0, c.1 - rr - 1.0),
                size: 11.0,
                text: i.to_string(),
            });
        }
    }
}

/// A legend entry's swatch.
enum Swatch {
    Line((u8, u8, u8), bool, f64),
    Area,
    Dot((u8, u8, u8)),
}

fn legend(v: &NetworkView<'_>, out: &mut Vec<Shape>) {
    let x = WIDTH - 320.0;
    let mut rows = vec![
        (
            Swatch::Line(SHARED, false, 2.5),
            "physical and communication edge".to_string(),
        ),
        (
            Swatch::Line(PHYSICAL, false, 1.8),
            "physical edge only".to_string(),
        ),
        (
            Swatch::Line(COMM, true, 1.8),
            "communication edge only".to_string(),
        ),
    ];
    if let Some((a, _)) = v.agent {
        rows.push((Swatch::Area, "the agent's cover sets (colours)".into()));
        rows.push((Swatch::Dot(AGENT), format!("agent {a}")));
        rows.push((Swatch::Dot((40, 40, 40)), "its physical neighbours".into()));
        rows.push((
            Swatch::Dot((255, 255, 255)),
            "other nodes of its sets".into(),
        ));
    } else {
        rows.push((Swatch::Area, "cover sets (colours)".into()));
    }
    for (k, (swatch, text)) in rows.into_iter().enumerate() {
        let y = TOP + 10.0 + 26.0 * k as f64;
        let class = "legend".to_string();
        out.push(match swatch {
            Swatch::Line(color, dashed, width) => Shape::Line {
                class,
                a: (x, y),
                b: (x + 30.0, y),
                color,
                width,
                dashed,
            },
            Swatch::Area => Shape::Polygon {
                class,
                points: vec![
                    (x, y - 8.0),
                    (x + 30.0, y - 8.0),
                    (x + 30.0, y + 8.0),
                    (x, y + 8.0),
                ],
                fill: SET_COLORS[0],
                opacity: 0.25,
            },
            Swatch::Dot(fill) => Shape::Circle {
                class,
                c: (x + 15.0, y),
                r: 6.0,
                fill,
                stroke: (0, 0, 0),
            },
        });
        out.push(Shape::Text {
            class: "legend".into(),
            at: (x + 40.0, y + 5.0),
            size: 14.0,
            text,
        });
    }
}

fn hex(c: (u8, u8, u8)) -> String {
    format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The drawing as SVG text.
fn svg(shapes: &[Shape]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{HEIGHT}" viewBox="0 0 {WIDTH} {HEIGHT}" font-family="DejaVu Sans, sans-serif">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    for sh in shapes {
        let _ = match sh {
            Shape::Polygon {
                class,
                points,
                fill,
                opacity,
            } => {
                let pts: Vec<String> = points
                    .iter()
                    .map(|p| format!("{:.1},{:.1}", p.0, p.1))
                    .collect();
                writeln!(
                    s,
                    r#"<polygon class="{class}" points="{}" fill="{}" fill-opacity="{opacity}" stroke="{}" stroke-opacity="0.6"/>"#,
                    pts.join(" "),
                    hex(*fill),
                    hex(*fill)
                )
            }
            Shape::Line {
                class,
                a,
                b,
                color,
                width,
                dashed,
            } => writeln!(
                s,
                r#"<line class="{class}" x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{}" stroke-width="{width:.2}"{}/>"#,
                a.0,
                a.1,
                b.0,
                b.1,
                hex(*color),
                if *dashed {
                    r#" stroke-dasharray="6 4""#
                } else {
                    ""
                }
            ),
            Shape::Circle {
                class,
                c,
                r,
                fill,
                stroke,
            } => writeln!(
                s,
                r#"<circle class="{class}" cx="{:.1}" cy="{:.1}" r="{r:.1}" fill="{}" stroke="{}"/>"#,
                c.0,
                c.1,
                hex(*fill),
                hex(*stroke)
            ),
            Shape::Text {
                class,
                at,
                size,
                text,
            } => writeln!(
                s,
                r#"<text class="{class}" x="{:.1}" y="{:.1}" font-size="{size}">{}</text>"#,
                at.0,
                at.1,
                escape(text)
            ),
        };
    }
    s.push_str("</svg>\n");
    s
}

/// The drawing through plotters (PNG).
fn bitmap(path: &Path, shapes: &[Shape]) -> Result<(), String> {
    crate::plot::register_font();
    let root = BitMapBackend::new(path, (WIDTH as u32, HEIGHT as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let p = |q: (f64, f64)| (q.0.round() as i32, q.1.round() as i32);
    let rgb = |c: (u8, u8, u8)| RGBColor(c.0, c.1, c.2);
    for sh in shapes {
        let r = match sh {
            Shape::Polygon {
                points,
                fill,
                opacity,
                ..
            } => {
                let pts: Vec<(i32, i32)> = points.iter().map(|&q| p(q)).collect();
                root.draw(&Polygon::new(pts, rgb(*fill).mix(*opacity).filled()))
            }
            Shape::Line {
                a,
                b,
                color,
                width,
                dashed,
                ..
            } => {
                let style = rgb(*color).stroke_width(width.round().max(1.0) as u32);
                if *dashed {
                    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
                    let len = (dx * dx + dy * dy).sqrt().max(1e-9);
                    let mut t = 0.0;
                    let mut res = Ok(());
                    while t < len && res.is_ok() {
                        let t2 = (t + 6.0).min(len);
                        let q1 = (a.0 + dx * t / len, a.1 + dy * t / len);
                        let q2 = (a.0 + dx * t2 / len, a.1 + dy * t2 / len);
                        res = root.draw(&PathElement::new(vec![p(q1), p(q2)], style));
                        t += 10.0;
                    }
                    res
                } else {
                    root.draw(&PathElement::new(vec![p(*a), p(*b)], style))
                }
            }
            Shape::Circle {
                c, r, fill, stroke, ..
            } => {
                let rr = r.round().max(1.0) as i32;
                root.draw(&Circle::new(p(*c), rr, rgb(*fill).filled()))
                    .and_then(|_| root.draw(&Circle::new(p(*c), rr, rgb(*stroke))))
            }
            Shape::Text { at, size, text, .. } => root.draw(&plotters::element::Text::new(
                text.clone(),
                p(*at),
                ("sans-serif", *size).into_font().color(&BLACK),
            )),
        };
        r.map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}

/// Draws `view` into `path`: SVG if it ends in `.svg`, else PNG.
///
/// # Errors
/// [`PlotError`] naming the file.
pub fn network(path: &Path, view: &NetworkView<'_>) -> Result<(), PlotError> {
    let err = |m: String| PlotError {
        path: path.display().to_string(),
        message: m,
    };
    let s = shapes(view);
    if path.extension().is_some_and(|e| e == "svg") {
        std::fs::write(path, svg(&s)).map_err(|e| err(e.to_string()))
    } else {
        bitmap(path, &s).map_err(err)
    }
}

/// The drawing as SVG text (for pages that embed it).
pub fn network_svg(view: &NetworkView<'_>) -> String {
    svg(&shapes(view))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hull_of_a_square_and_its_centre_is_the_square() {
        let h = convex_hull(vec![
            (0.0, 0.0),
            (1.0, 0.0),
            (1.0, 1.0),
            (0.0, 1.0),
            (0.5, 0.5),
        ]);
        assert_eq!(h.len(), 4);
        assert!(!h.contains(&(0.5, 0.5)));
    }
}
