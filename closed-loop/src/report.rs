//! `report.html`: one self-contained page per run (no server, no network
//! access, no scripts or fonts from elsewhere): the figures as data URIs,
//! the summary table and the command that reproduces the run.
//!
//! The page's geometry is fixed ([`figure_rect`]), so that a test can find
//! every figure on a screenshot.

use base64::Engine as _;

/// One figure of a report.
#[derive(Debug, Clone)]
pub struct Figure {
    /// The caption under it.
    pub caption: String,
    /// `image/svg+xml` or `image/png`.
    pub mime: &'static str,
    /// The file's bytes.
    pub bytes: Vec<u8>,
}

/// A report page.
#[derive(Debug, Clone, Default)]
pub struct Report {
    /// The page's heading.
    pub title: String,
    /// The command that reproduces the run.
    pub command: String,
    /// The summary table's rows (name, value).
    pub summary: Vec<(String, String)>,
    /// The figures, in order.
    pub figures: Vec<Figure>,
}

/// Page width and the heading's height, in CSS pixels.
pub const PAGE_WIDTH: u32 = 1000;
/// The heading's height.
pub const HEADER_HEIGHT: u32 = 90;
/// A figure's image height.
pub const FIGURE_HEIGHT: u32 = 700;
/// A figure's caption height.
pub const CAPTION_HEIGHT: u32 = 40;

/// Where figure `k` is drawn on the page: `(x, y, width, height)` in CSS
/// pixels.
pub fn figure_rect(k: usize) -> (u32, u32, u32, u32) {
    let y = HEADER_HEIGHT + k as u32 * (FIGURE_HEIGHT + CAPTION_HEIGHT);
    (0, y, PAGE_WIDTH, FIGURE_HEIGHT)
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

impl Report {
    /// The page.
    pub fn html(&self) -> String {
        let (w, hh, fh, ch) = (PAGE_WIDTH, HEADER_HEIGHT, FIGURE_HEIGHT, CAPTION_HEIGHT);
        let mut s = format!(
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
             <title>{}</title><style>\n\
             body{{margin:0;width:{w}px;font-family:sans-serif;color:#222;background:#fff}}\n\
             header{{height:{hh}px;box-sizing:border-box;padding:24px 12px 0;overflow:hidden}}\n\
             h1{{margin:0;font-size:24px}} h2{{font-size:18px;margin:16px 12px 8px}}\n\
             figure{{margin:0;width:{w}px;height:{}px;overflow:hidden}}\n\
             figure img{{display:block;width:{w}px;height:{fh}px;object-fit:contain}}\n\
             figcaption{{height:{ch}px;line-height:{ch}px;padding-left:12px;color:#444}}\n\
             table{{border-collapse:collapse;margin:0 12px}} td,th{{border:1px solid #ccc;padding:4px 10px;text-align:left}}\n\
             pre{{margin:0 12px 24px;padding:10px;background:#f3f3f3;white-space:pre-wrap;word-break:break-all}}\n\
             </style></head><body>\n<header><h1>{}</h1></header>\n",
            escape(&self.title),
            fh + ch,
            escape(&self.title)
        );
        let b64 = base64::engine::general_purpose::STANDARD;
        for (k, f) in self.figures.iter().enumerate() {
            s += &format!(
                "<figure id=\"figure-{k}\"><img alt=\"{}\" src=\"data:{};base64,{}\"><figcaption>{}</figcaption></figure>\n",
                escape(&f.caption),
                f.mime,
                b64.encode(&f.bytes),
                escape(&f.caption)
            );
        }
        s += "<section><h2>Summary</h2><table>\n";
        for (k, v) in &self.summary {
            s += &format!("<tr><th>{}</th><td>{}</td></tr>\n", escape(k), escape(v));
        }
        s += "</table></section>\n<section><h2>Reproduce</h2><pre>";
        s += &escape(&self.command);
        s += "</pre></section>\n</body></html>\n";
        s
    }
}

/// The rows of a summary table from a JSON object: one per key, nested
/// objects flattened as `outer.inner`, numbers as JSON writes them.
pub fn summary_rows(v: &serde_json::Value) -> Vec<(String, String)> {
    fn walk(prefix: &str, v: &serde_json::Value, out: &mut Vec<(String, String)>) {
        match v {
            serde_json::Value::Object(m) => {
                for (k, x) in m {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(&key, x, out);
                }
            }
            serde_json::Value::String(s) => out.push((prefix.to_string(), s.clone())),
            x => {
                let text = x.to_string();
                let short = if text.len() > 300 {
                    format!("{}... ({} characters)", &text[..300], text.len())
                } else {
                    text
                };
                out.push((prefix.to_string(), short));
            }
        }
    }
    let mut out = Vec::new();
    walk("", v, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_page_embeds_its_figures_and_escapes_its_text() {
        let r = Report {
            title: "a <run>".into(),
            command: "cbdo simulate \"d.json\"".into(),
            summary: summary_rows(&serde_json::json!({"I_xr": 1.5, "integrator": {"steps": 3}})),
            figures: vec![Figure {
                caption: "x & y".into(),
                mime: "image/svg+xml",
                bytes: b"<svg/>".to_vec(),
            }],
        };
        let h = r.html();
        assert!(h.contains("<h1>a &lt;run&gt;</h1>"));
        assert!(h.contains("data:image/svg+xml;base64,PHN2Zy8+"));
        assert!(h.contains("<th>integrator.steps</th><td>3</td>"));
        assert!(h.contains("cbdo simulate &quot;d.json&quot;"));
        assert!(!h.contains("http"));
        assert_eq!(
            figure_rect(1).1,
            HEADER_HEIGHT + FIGURE_HEIGHT + CAPTION_HEIGHT
        );
    }
}
