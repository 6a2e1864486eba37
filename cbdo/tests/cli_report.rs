//! `report.html` as a user opens it: self-contained (nothing fetched), and
//! in headless Chromium it loads without console errors and shows every
//! figure where the page puts it (the screenshot is not blank there).
//!
//! Chromium is Debian's `chromium` (`/usr/bin/chromium`, or
//! `CBDO_CHROMIUM`). Without it the browser half is skipped with a note,
//! unless `CBDO_REQUIRE_CHROMIUM` is set (as `.ci/run` does, having
//! installed it): then its absence fails the test.

use std::path::{Path, PathBuf};
use std::process::Command;

use closed_loop::report::{figure_rect, FIGURE_HEIGHT};

mod common;

use common::{cbdo, grids};

fn tmp(name: &str) -> common::Scratch {
    common::tmp("report", name)
}

fn chromium() -> Option<PathBuf> {
    let p = std::env::var_os("CBDO_CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    if p.is_file() {
        return Some(p);
    }
    assert!(
        std::env::var_os("CBDO_REQUIRE_CHROMIUM").is_none(),
        "CBDO_REQUIRE_CHROMIUM is set but there is no Chromium at {}",
        p.display()
    );
    eprintln!(
        "note: no Chromium at {}: the browser check is skipped",
        p.display()
    );
    None
}

/// The page without its data URIs: what a browser could fetch.
fn without_data(html: &str) -> String {
    let mut out = String::new();
    let mut rest = html;
    while let Some(i) = rest.find("\"data:") {
        out += &rest[..i];
        let after = &rest[i + 1..];
        rest = &after[after.find('"').map_or(after.len(), |j| j + 1)..];
    }
    out + rest
}

/// Opens the page in headless Chromium and screenshots it; returns the
/// RGB rows and the browser's log.
fn screenshot(browser: &Path, page: &Path, height: u32, dir: &Path) -> (Vec<Vec<[u8; 3]>>, String) {
    let shot = dir.join("shot.png");
    let profile = dir.join("chromium-profile");
    let out = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--hide-scrollbars",
            "--force-device-scale-factor=1",
            "--enable-logging=stderr",
            "--v=0",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("--window-size=1000,{height}"))
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!("file://{}", page.display()))
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(shot.is_file(), "no screenshot; Chromium said:\n{log}");
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&shot).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let ch = info.color_type.samples();
    let rows = (0..info.height as usize)
        .map(|y| {
            (0..info.width as usize)
                .map(|x| {
                    let p = (y * info.width as usize + x) * ch;
                    [buf[p], buf[p + 1], buf[p + 2]]
                })
                .collect()
        })
        .collect();
    (rows, log)
}

/// Checks a report: self-contained, `figures` figures, and on screen each
/// of them drawn (many pixels off white in its rectangle).
fn check_report(page: &Path, figures: usize, dir: &Path) {
    let html = std::fs::read_to_string(page).unwrap();
    assert_eq!(html.matches("<figure ").count(), figures);
    let bare = without_data(&html);
    for fetch in ["http:", "https:", "<script", "<link", "@import", "url("] {
        assert!(
            !bare.contains(fetch),
            "the page would fetch or run something: {fetch}"
        );
    }
    assert!(html.contains("<h2>Summary</h2>") && html.contains("I_xr"));
    assert!(html.contains("<h2>Reproduce</h2><pre>cbdo "));
    let Some(browser) = chromium() else {
        return;
    };
    let (_, y, _, _) = figure_rect(figures - 1);
    let height = y + FIGURE_HEIGHT + 200;
    let (rows, log) = screenshot(&browser, page, height, dir);
    for line in log.lines() {
        assert!(
            !(line.contains("CONSOLE")
                || line.contains("Uncaught")
                || line.contains("Failed to load")),
            "console: {line}"
        );
    }
    for k in 0..figures {
        let (x0, y0, w, h) = figure_rect(k);
        let mut inked = 0usize;
        for row in &rows[y0 as usize..(y0 + h) as usize] {
            for p in &row[x0 as usize..(x0 + w).min(row.len() as u32) as usize] {
                if p.iter().any(|&c| c < 200) {
                    inked += 1;
                }
            }
        }
        let frac = inked as f64 / (w * h) as f64;
        assert!(
            frac > 0.005,
            "figure {k} looks blank: {:.4} % inked",
            frac * 100.0
        );
    }
    // and below the last figure's caption the table, not a figure
    assert!(rows.len() >= height as usize - 1);
}

#[test]
fn the_demo_report_opens_and_shows_every_figure() {
    let d = tmp("demo");
    let st = cbdo()
        .args([
            "demo",
            "--nodes",
            "20",
            "--initial-states",
            "1",
            "--no-baseline",
            "--out",
        ])
        .arg(d.join("out"))
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    check_report(&d.join("out/report.html"), 9, &d);
}

#[test]
fn the_simulate_report_opens_and_shows_every_figure() {
    let d = tmp("simulate");
    let design = d.join("design.json");
    let st = cbdo()
        .arg("design")
        .arg("--physical")
        .arg(grids().join("case14.csv"))
        .arg("--comm")
        .arg(grids().join("case14.comm.csv"))
        .args(["--theta", "7", "--out"])
        .arg(&design)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let st = cbdo()
        .arg("simulate")
        .arg(&design)
        .arg("--out")
        .arg(d.join("run"))
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let page = d.join("run/report.html");
    let html = std::fs::read_to_string(&page).unwrap();
    // the command that reproduces it, with the design file named
    assert!(
        html.contains(&format!("cbdo simulate {}", design.display())),
        "{}",
        &html[html.len() - 400..]
    );
    check_report(&page, 3, &d);
}
