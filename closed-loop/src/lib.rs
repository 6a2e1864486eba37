//! Closed-loop assembly and simulation of the cover-based distributed
//! observer, and the `cbdo` command-line program.
//!
//! This crate will hold the sparse closed loop of MODEL.md §4–6 (plant plus
//! every estimate), the stiff integrators and the performance index; the
//! `cbdo` binary lives here (`src/main.rs`).

#[cfg(doctest)]
#[doc = include_str!("../../README.md")]
struct ReadmeDoctests;
