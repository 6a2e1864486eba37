//! A small team of threads for the integrator's data-parallel passes.
//!
//! One BDF step of a large loop is a handful of passes of tens of
//! microseconds each: the product with `M`, the block solves, the vector
//! updates of the method. A work-stealing pool's workers fall asleep
//! between such passes, and waking one (a futex, on a virtual machine an
//! interrupt between processors) costs about as much as the pass. A
//! team's workers instead spin between passes for a bounded time (then
//! park), so that a pass is handed out in well under a microsecond.
//!
//! [`scope`] runs a closure with a team of as many threads as the current
//! rayon pool has (so `RAYON_NUM_THREADS` sets it); inside that closure,
//! on the calling thread, [`broadcast`] runs a job on every member, the
//! caller being part 0. Anywhere else (no team, a worker thread, or inside
//! a job) [`broadcast`] runs the job alone as part 0 of 1, so code written
//! with it is correct whether or not a team is there.
//!
//! [`chunked`] is the elementwise pass built on it: vectors split into
//! fixed chunks, each chunk's partial sum kept apart and added in chunk
//! order, so a reduction gives the same bits for any number of threads.
//!
//! **Measured against rayon**, the pool it stands in for ([`scope_rayon`]
//! hands the same pieces to rayon's `par_iter` and `broadcast`, with the
//! same bits): `cargo run --release -p bench-suite --bin scaling --
//! threads`, the paper's example at theta = 15 over 10 s, two threads,
//! alternating runs, best of each. At 1,000 nodes (23,940 states) the team
//! takes 395 ms, rayon 473 ms and one thread 654 ms; at 10,000 nodes
//! (232,400 states) 6.22 s, 6.91 s and 10.95 s. Of the gain of two threads
//! over one, rayon keeps about half at 1,000 nodes and three quarters at
//! 10,000; the team's 1.20x and 1.11x over rayon are beyond the run-to-run
//! noise of the 1,000-node case (about 10 %), at the edge of it at 10,000.
//! At 47 nodes (1,272 states) one thread is fastest (28 ms; the team 33 ms,
//! rayon 49 ms), which is why the loop uses a team only from 5,000 states.

use std::cell::{Cell, UnsafeCell};
use std::marker::PhantomData;
use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// A job: called with `(part, parts)`.
type Job<'a> = &'a (dyn Fn(usize, usize) + Sync);

/// How long a worker spins for the next job before it parks.
const SPIN: Duration = Duration::from_micros(200);

struct Shared {
    /// incremented by the caller for every job (and to stop)
    epoch: AtomicUsize,
    /// incremented by every worker when it finishes a job
    done: AtomicUsize,
    /// workers parked (or about to park)
    parked: AtomicUsize,
    stop: AtomicBool,
    panicked: AtomicBool,
    /// the current job, written by the caller before it bumps `epoch` and
    /// read by the workers after they see the bump
    job: UnsafeCell<Option<Job<'static>>>,
}

// SAFETY: `job` is written only by the team's caller while no worker reads
// it (all workers have finished the previous job: `done` is complete) and
// read by workers only between an `epoch` bump (release / acquire) and
// their `done` increment; the other fields are atomics.
unsafe impl Sync for Shared {}

/// The team of the calling thread (see [`scope`]).
struct Team<'s> {
    shared: &'s Shared,
    workers: Vec<std::thread::Thread>,
}

thread_local! {
    /// The team this thread leads, and whether a job is running on it.
    static CURRENT: Cell<Option<*const Team<'static>>> = const { Cell::new(None) };
    static IN_JOB: Cell<bool> = const { Cell::new(false) };
    /// This thread hands its passes to rayon's pool (see [`scope_rayon`]).
    static ON_RAYON: Cell<bool> = const { Cell::new(false) };
}

impl Team<'_> {
    fn parts(&self) -> usize {
        self.workers.len() + 1
    }

    fn run(&self, job: Job<'_>) {
        let parts = self.parts();
        let workers = self.workers.len();
        // SAFETY: the lifetime is erased only for the duration of this call:
        // the `Wait` guard below returns (or unwinds) only after every worker
        // has finished the job, and no worker touches it afterwards.
        let erased: Job<'static> = unsafe { std::mem::transmute::<Job<'_>, Job<'static>>(job) };
        let target = self.shared.done.load(Ordering::Acquire) + workers;
        // SAFETY: every worker has finished the previous job (the previous
        // call waited for it), so none reads `job` now.
        unsafe { *self.shared.job.get() = Some(erased) };
        self.shared.epoch.fetch_add(1, Ordering::SeqCst);
        if self.shared.parked.load(Ordering::SeqCst) > 0 {
            for w in &self.workers {
                w.unpark();
            }
        }
        struct Wait<'a>(&'a Shared, usize);
        impl Drop for Wait<'_> {
            fn drop(&mut self) {
                let mut spins = 0u32;
                while self.0.done.load(Ordering::Acquire) < self.1 {
                    spins += 1;
                    if spins < 1 << 14 {
                        std::hint::spin_loop();
                    } else {
                        // a worker was descheduled: let it run
                        std::thread::yield_now();
                    }
                }
            }
        }
        let wait = Wait(self.shared, target);
        IN_JOB.with(|f| f.set(true));
        struct Leave;
        impl Drop for Leave {
            fn drop(&mut self) {
                IN_JOB.with(|f| f.set(false));
            }
        }
        let leave = Leave;
        job(0, parts);
        drop(leave);
        drop(wait);
        if self.shared.panicked.swap(false, Ordering::AcqRel) {
            panic!("a job panicked on a worker thread of the team");
        }
    }
}

fn work(shared: &Shared, part: usize, parts: usize) {
    // the team is made before its first job: epoch 0 is the one to wait past
    let mut seen = 0;
    loop {
        let start = Instant::now();
        let mut spins = 0u32;
        loop {
            if shared.epoch.load(Ordering::Acquire) != seen {
                break;
            }
            spins = spins.wrapping_add(1);
            if spins % 64 != 0 || start.elapsed() < SPIN {
                std::hint::spin_loop();
                continue;
            }
            shared.parked.fetch_add(1, Ordering::SeqCst);
            if shared.epoch.load(Ordering::SeqCst) == seen {
                std::thread::park();
            }
            shared.parked.fetch_sub(1, Ordering::SeqCst);
        }
        seen = shared.epoch.load(Ordering::Acquire);
        if shared.stop.load(Ordering::Acquire) {
            return;
        }
        // SAFETY: the caller wrote the job before the bump we saw and keeps
        // it alive until our `done` increment below.
        let job = unsafe { (*shared.job.get()).expect("a job is set before the epoch moves") };
        let ok = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| job(part, parts)));
        if ok.is_err() {
            shared.panicked.store(true, Ordering::Release);
        }
        shared.done.fetch_add(1, Ordering::Release);
    }
}

/// Runs `f` with a team of `rayon::current_num_threads()` threads (the
/// calling thread and that many minus one workers) when that is more than
/// one, the caller is not a rayon worker (parallel runs, such as the
/// demo's sweep, keep one thread each) and not already in a team;
/// otherwise runs `f` directly. Inside `f`, [`broadcast`] on this thread
/// uses the team.
pub fn scope<R>(f: impl FnOnce() -> R) -> R {
    let threads = rayon::current_num_threads();
    if threads < 2
        || rayon::current_thread_index().is_some()
        || CURRENT.with(|c| c.get()).is_some()
        || ON_RAYON.with(|r| r.get())
    {
        return f();
    }
    scope_with(threads, f)
}

/// [`scope`] with an explicit number of threads. With one (or zero) the
/// team is the calling thread alone: [`broadcast`] runs every job as part
/// 0 of 1, and a [`scope`] inside `f` makes no other team.
pub fn scope_with<R>(threads: usize, f: impl FnOnce() -> R) -> R {
    let threads = threads.max(1);
    let shared = Shared {
        epoch: AtomicUsize::new(0),
        done: AtomicUsize::new(0),
        parked: AtomicUsize::new(0),
        stop: AtomicBool::new(false),
        panicked: AtomicBool::new(false),
        job: UnsafeCell::new(None),
    };
    std::thread::scope(|s| {
        let shared = &shared;
        let workers: Vec<std::thread::Thread> = (1..threads)
            .map(|part| {
                s.spawn(move || work(shared, part, threads))
                    .thread()
                    .clone()
            })
            .collect();
        // stops the workers however `f` ends (the scope then joins them)
        struct Stop<'a>(&'a Shared, &'a [std::thread::Thread]);
        impl Drop for Stop<'_> {
            fn drop(&mut self) {
                self.0.stop.store(true, Ordering::Release);
                self.0.epoch.fetch_add(1, Ordering::SeqCst);
                for w in self.1 {
                    w.unpark();
                }
            }
        }
        let team = Team {
            shared,
            workers: workers.clone(),
        };
        let _stop = Stop(shared, &workers);
        let previous =
            CURRENT.with(|c| c.replace(Some(std::ptr::from_ref(&team).cast::<Team<'static>>())));
        struct Restore(Option<*const Team<'static>>);
        impl Drop for Restore {
            fn drop(&mut self) {
                CURRENT.with(|c| c.set(self.0));
            }
        }
        let _restore = Restore(previous);
        f()
    })
}

/// Runs `f` with the passes of this thread handed to rayon's current
/// pool instead of a team: [`pieces`] (and so [`chunked`], [`scan`],
/// [`ranges`]) becomes a `par_iter` over the pieces, [`broadcast`]
/// `rayon::broadcast`, and a [`scope`] inside `f` makes no team. The
/// pieces and their partial sums are the same, so the results are the same
/// bits. It exists to measure the team against the pool it replaces
/// (`scaling threads` in `bench-suite`).
pub fn scope_rayon<R>(f: impl FnOnce() -> R) -> R {
    struct Restore(bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            ON_RAYON.with(|r| r.set(self.0));
        }
    }
    let _restore = Restore(ON_RAYON.with(|r| r.replace(true)));
    f()
}

/// Whether this thread's passes go to rayon (in [`scope_rayon`], outside
/// a job and outside rayon's own workers).
fn on_rayon() -> bool {
    ON_RAYON.with(|r| r.get())
        && !IN_JOB.with(|f| f.get())
        && rayon::current_thread_index().is_none()
}

/// The number of parts [`broadcast`] would run now.
pub fn parts() -> usize {
    if IN_JOB.with(|f| f.get()) {
        return 1;
    }
    if on_rayon() {
        return rayon::current_num_threads();
    }
    CURRENT.with(|c| match c.get() {
        // SAFETY: the pointer is set by `scope_with` for the lifetime of
        // its team and reset before the team is dropped.
        Some(t) => unsafe { (*t).parts() },
        None => 1,
    })
}

/// Runs `job(part, parts)` for every `part in 0..parts` (on the team's
/// threads when this thread leads one, else `job(0, 1)` here) and returns
/// when all have finished. A panic in a part is raised here.
pub fn broadcast(job: &(dyn Fn(usize, usize) + Sync)) {
    if IN_JOB.with(|f| f.get()) {
        job(0, 1);
        return;
    }
    if on_rayon() {
        rayon::broadcast(|ctx| job(ctx.index(), ctx.num_threads()));
        return;
    }
    match CURRENT.with(|c| c.get()) {
        // SAFETY: as in `parts`.
        Some(t) => unsafe { (*t).run(job) },
        None => job(0, 1),
    }
}

/// Runs `body(k)` for every `k in 0..count` and returns when all are
/// done. Each thread of the team owns a contiguous share of the pieces
/// and takes them in order, so that the same thread handles the same
/// pieces from one pass to the next (and finds their data in its cache);
/// a thread done with its share takes what is left of the others' (so a
/// thread slowed by the machine or by a cold cache does less).
pub fn pieces(count: usize, body: &(dyn Fn(usize) + Sync)) {
    let parts = parts();
    if count <= 1 || parts == 1 {
        (0..count).for_each(body);
        return;
    }
    if on_rayon() {
        use rayon::iter::{IntoParallelIterator, ParallelIterator};
        (0..count).into_par_iter().for_each(body);
        return;
    }
    /// One cache line per counter, so that threads do not contend.
    #[repr(align(128))]
    struct Next(AtomicUsize);
    let next: Vec<Next> = (0..parts)
        .map(|t| Next(AtomicUsize::new(share(count, t, parts).start)))
        .collect();
    // every share is visited, even if the job runs alone
    broadcast(&|me, _| {
        for q in 0..parts {
            let owner = (me + q) % parts;
            let end = share(count, owner, parts).end;
            loop {
                let k = next[owner].0.fetch_add(1, Ordering::Relaxed);
                if k >= end {
                    break;
                }
                body(k);
            }
        }
    });
}

/// How many pieces a pass over `0..n` in chunks of `CHUNK` has.
fn chunk_count(n: usize) -> usize {
    n.div_ceil(CHUNK)
}

/// The `part`-th of `parts` nearly equal ranges of `0..n`.
pub fn share(n: usize, part: usize, parts: usize) -> Range<usize> {
    n * part / parts..n * (part + 1) / parts
}

/// Mutable access to disjoint ranges of one slice from several threads.
pub(crate) struct Disjoint<'a> {
    ptr: *mut f64,
    len: usize,
    _life: PhantomData<&'a mut [f64]>,
}

// SAFETY: access goes through `range`, whose callers guarantee that the
// ranges used concurrently are disjoint.
unsafe impl Sync for Disjoint<'_> {}

impl<'a> Disjoint<'a> {
    pub(crate) fn new(s: &'a mut [f64]) -> Self {
        Disjoint {
            ptr: s.as_mut_ptr(),
            len: s.len(),
            _life: PhantomData,
        }
    }

    /// # Safety
    /// No two live results (on any thread) may overlap.
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn range(&self, r: Range<usize>) -> &mut [f64] {
        assert!(r.start <= r.end && r.end <= self.len, "range out of bounds");
        // SAFETY: in bounds (checked); exclusive by the caller's guarantee.
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(r.start), r.end - r.start) }
    }

    /// # Safety
    /// No other thread may access index `i` at the same time.
    #[inline]
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn at(&self, i: usize) -> &mut f64 {
        assert!(i < self.len, "index out of bounds");
        // SAFETY: in bounds (checked); exclusive by the caller's guarantee.
        unsafe { &mut *self.ptr.add(i) }
    }
}

/// The body of a [`chunked`] pass: the chunk's range and its part of each
/// vector in, the chunk's partial sum out.
pub type ChunkBody<'a, const K: usize> = dyn Fn(Range<usize>, [&mut [f64]; K]) -> f64 + Sync + 'a;

/// Elementwise passes are split into chunks of this many entries.
pub const CHUNK: usize = 2048;

/// Runs `body(range, slices)` over `0..n` in chunks of [`CHUNK`] (`n` the
/// common length of `vectors`; `slices` the chunk's part of each), the
/// chunks shared among the team's threads, and returns the sum of the
/// values `body` returns, added in chunk order: the same bits for any
/// number of threads. `scratch` holds the chunks' partial sums.
pub fn chunked<const K: usize>(
    vectors: [&mut [f64]; K],
    scratch: &mut Vec<f64>,
    body: &ChunkBody<'_, K>,
) -> f64 {
    let n = vectors.first().map_or(0, |v| v.len());
    assert!(
        vectors.iter().all(|v| v.len() == n),
        "chunked vectors must have equal lengths"
    );
    let chunks = chunk_count(n);
    scratch.clear();
    scratch.resize(chunks, 0.0);
    let views = vectors.map(Disjoint::new);
    let sums = Disjoint::new(scratch);
    pieces(chunks, &|c| {
        let r = c * CHUNK..((c + 1) * CHUNK).min(n);
        // SAFETY: chunk ranges of different `c` are disjoint and every `c`
        // is run once.
        let slices: [&mut [f64]; K] = std::array::from_fn(|k| unsafe { views[k].range(r.clone()) });
        let s = body(r, slices);
        // SAFETY: as above, slot `c` is this chunk's.
        unsafe { *sums.at(c) = s };
    });
    scratch.iter().sum()
}

/// Runs `body(range)` over the chunks of `0..n` (as [`chunked`], with
/// nothing to write) and leaves each chunk's value in `values`.
pub fn scan(n: usize, values: &mut Vec<f64>, body: &(dyn Fn(Range<usize>) -> f64 + Sync)) {
    let chunks = chunk_count(n);
    values.clear();
    values.resize(chunks, 0.0);
    let out = Disjoint::new(values);
    pieces(chunks, &|c| {
        let s = body(c * CHUNK..((c + 1) * CHUNK).min(n));
        // SAFETY: slot `c` belongs to this chunk alone, run once.
        unsafe { *out.at(c) = s };
    });
}

/// Runs `body(rows, piece)` for the ranges `bounds[k]..bounds[k + 1]` of
/// `out` (`bounds` increasing from 0 to `out.len()`), the ranges shared
/// among the team's threads as [`pieces`].
pub fn ranges(out: &mut [f64], bounds: &[usize], body: &(dyn Fn(Range<usize>, &mut [f64]) + Sync)) {
    assert!(
        bounds.first() == Some(&0)
            && bounds.last() == Some(&out.len())
            && bounds.windows(2).all(|w| w[0] <= w[1]),
        "ranges: bounds must increase from 0 to the length"
    );
    let view = Disjoint::new(out);
    pieces(bounds.len() - 1, &|k| {
        let r = bounds[k]..bounds[k + 1];
        // SAFETY: the ranges of different `k` are disjoint (increasing
        // bounds) and every `k` is run once.
        let piece = unsafe { view.range(r.clone()) };
        body(r, piece);
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    #[test]
    fn every_part_runs_once_per_job() {
        scope_with(3, || {
            assert_eq!(parts(), 3);
            for _ in 0..1000 {
                let seen = Mutex::new(Vec::new());
                broadcast(&|p, n| seen.lock().unwrap().push((p, n)));
                let mut s = seen.into_inner().unwrap();
                s.sort_unstable();
                assert_eq!(s, vec![(0, 3), (1, 3), (2, 3)]);
            }
        });
        assert_eq!(parts(), 1);
    }

    #[test]
    fn nested_broadcast_runs_alone() {
        scope_with(2, || {
            let count = AtomicUsize::new(0);
            broadcast(&|_, _| {
                assert_eq!(parts(), 1);
                broadcast(&|p, n| {
                    assert_eq!((p, n), (0, 1));
                    count.fetch_add(1, Ordering::Relaxed);
                });
            });
            assert_eq!(count.load(Ordering::Relaxed), 2);
        });
    }

    #[test]
    fn workers_that_parked_wake_up() {
        scope_with(2, || {
            for _ in 0..3 {
                std::thread::sleep(SPIN * 5);
                let count = AtomicUsize::new(0);
                broadcast(&|_, _| {
                    count.fetch_add(1, Ordering::Relaxed);
                });
                assert_eq!(count.load(Ordering::Relaxed), 2);
            }
        });
    }

    #[test]
    fn a_panic_on_a_worker_reaches_the_caller() {
        let r = std::panic::catch_unwind(|| {
            scope_with(2, || {
                broadcast(&|p, _| {
                    if p == 1 {
                        panic!("part 1 fails");
                    }
                })
            })
        });
        assert!(r.is_err());
    }

    #[test]
    fn chunked_sums_have_the_same_bits_for_any_team() {
        let n = 5 * CHUNK + 123;
        let x: Vec<f64> = (0..n)
            .map(|i| ((i * 7919) % 1000) as f64 * 1e-3 + 1e-9)
            .collect();
        let run = |threads: usize| {
            let pass = || {
                let mut y = vec![0.0; n];
                let mut z = vec![1.0; n];
                let mut scratch = Vec::new();
                let s = chunked([&mut y, &mut z], &mut scratch, &|r, [y, z]| {
                    let mut s = 0.0;
                    for ((yi, zi), xi) in y.iter_mut().zip(z.iter_mut()).zip(&x[r]) {
                        *yi = 2.0 * xi;
                        *zi += xi;
                        s += xi * xi;
                    }
                    s
                });
                (s, y, z)
            };
            // 0: rayon's global pool instead of a team
            if threads == 0 {
                return scope_rayon(|| {
                    assert_eq!(parts(), rayon::current_num_threads());
                    // a scope inside makes no team
                    scope(|| assert!(CURRENT.with(|c| c.get()).is_none()));
                    pass()
                });
            }
            scope_with(threads, pass)
        };
        let (s1, y1, z1) = run(1);
        for t in [2, 3, 4, 0] {
            let (s, y, z) = run(t);
            assert_eq!(s.to_bits(), s1.to_bits());
            assert_eq!(y, y1);
            assert_eq!(z, z1);
        }
        let direct: f64 = x.iter().map(|v| v * v).sum();
        assert!((s1 - direct).abs() <= 1e-12 * direct);
        assert!(y1
            .iter()
            .zip(&x)
            .all(|(y, x)| y.to_bits() == (2.0 * x).to_bits()));
    }

    #[test]
    fn ranges_cover_every_row_once() {
        scope_with(2, || {
            let mut out = vec![0.0; 100];
            let bounds = [0, 10, 10, 55, 100];
            ranges(&mut out, &bounds, &|r, piece| {
                for (k, o) in r.zip(piece.iter_mut()) {
                    *o += k as f64;
                }
            });
            assert!(out
                .iter()
                .enumerate()
                .all(|(k, &o)| o.to_bits() == (k as f64).to_bits()));
        });
    }
}
