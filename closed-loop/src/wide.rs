//! The integration's hot loops compiled twice: for the x86-64 baseline
//! (SSE2, two `f64` to a vector, what every x86-64 processor runs and
//! what a default build targets) and with AVX2 (four), the version chosen
//! at every call by what the processor has.
//!
//! The results have the same bits either way. AVX2 only widens the
//! vectors of loops the compiler vectorises anyway: Rust neither
//! reassociates nor contracts floating-point operations, so every sum and
//! product is formed in the same order with the same roundings (FMA is
//! not enabled: a fused multiply-add would round once where the source
//! rounds twice). A test runs the paper's loop both ways and compares
//! every bit (`tests/wide_kernels.rs`).
//!
//! On the paper's 47-node loop (one thread) the simulation's instructions
//! went from 342 M to 290 M (a build for this processor alone, `-C
//! target-cpu=native`, runs 283 M), and alternating runs took 21.4 / 21.9
//! ms (best / median) against 24.3 / 24.7 ms, with the same bits.
//!
//! A kernel is wrapped by the crate's `twice!` and called through `pick!`; a
//! helper it calls widens with it only when inlined into it, so the small
//! helpers of the hot loops are `#[inline(always)]`.

use std::sync::atomic::{AtomicBool, Ordering};

static ENABLED: AtomicBool = AtomicBool::new(true);

/// Whether the wide versions run where the processor has them (default
/// `true`). Turning them off changes no result, only the speed.
pub fn set_enabled(on: bool) {
    ENABLED.store(on, Ordering::Relaxed);
}

/// Whether the wide versions run on this processor now.
#[inline]
pub fn active() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        ENABLED.load(Ordering::Relaxed) && std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Defines a function twice from one body: `$name` for the baseline and,
/// on x86-64, `$wide` with AVX2 enabled (closures in the body inherit it).
/// The caller picks one with [`pick!`].
macro_rules! twice {
    ($(#[$m:meta])* $vis:vis fn $name:ident / $wide:ident $(<$($g:tt),*>)? ($($p:tt)*) $(-> $r:ty)? $body:block) => {
        $(#[$m])*
        $vis fn $name $(<$($g),*>)? ($($p)*) $(-> $r)? $body
        $(#[$m])*
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        $vis fn $wide $(<$($g),*>)? ($($p)*) $(-> $r)? $body
    };
}

/// `$wide` where [`active`] says so, else `$base` (two calls of the
/// versions [`twice!`] made).
macro_rules! pick {
    ($wide:expr, $base:expr) => {{
        #[cfg(target_arch = "x86_64")]
        let out = if $crate::wide::active() {
            // SAFETY: the processor has AVX2 (`active` checked it).
            unsafe { $wide }
        } else {
            $base
        };
        #[cfg(not(target_arch = "x86_64"))]
        let out = $base;
        out
    }};
}

pub(crate) use {pick, twice};
