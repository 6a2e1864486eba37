//! Transparent huge pages for a program's heap.
//!
//! A step of a large loop streams every array of the simulation (the
//! operators, the block factors, the BDF's vectors: tens of MiB from a
//! few thousand nodes up). Backed by 2 MiB pages instead of 4 KiB ones
//! they are found with far fewer page-table walks, and the simulation runs
//! 7–20 % faster from 1,000 nodes up (measured on the paper's example at
//! 1,000, 3,000 and 10,000 nodes; no difference at 47; peak memory a few
//! per cent higher).
//!
//! Linux backs memory with transparent huge pages where the program asks
//! for them (the `madvise` mode, the usual default), and glibc's allocator
//! asks for its heap when its tunable `glibc.malloc.hugetlb=1` is set —
//! which it reads only when the program starts. So [`prefer_huge_pages`],
//! called first thing in `main`, starts the program again in place (same
//! process, arguments and streams) with that tunable set. It does nothing
//! where that cannot help (another system or C library, huge pages off or
//! already used for all memory), when `GLIBC_TUNABLES` is already set (so
//! `GLIBC_TUNABLES= cbdo ...` turns it off, and the restarted program does
//! not restart again), or if the restart fails (the program goes on as it
//! is). A library user can set the same variable for their own program.
//! The restarted program has `CBDO_RESTARTED_FOR_HUGE_PAGES` set
//! ([`restarted_for_huge_pages`]).

/// Restarts the program with glibc's heap on transparent huge pages
/// where that helps (see the [module](self) documentation); returns only
/// if it does not.
pub fn prefer_huge_pages() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        use std::os::unix::process::CommandExt;
        if std::env::var_os("GLIBC_TUNABLES").is_some() {
            return;
        }
        let mode = std::fs::read_to_string("/sys/kernel/mm/transparent_hugepage/enabled")
            .unwrap_or_default();
        if !mode.contains("[madvise]") {
            return;
        }
        let Ok(exe) = std::env::current_exe() else {
            return;
        };
        let mut args = std::env::args_os();
        let mut cmd = std::process::Command::new(exe);
        if let Some(arg0) = args.next() {
            cmd.arg0(arg0);
        }
        // `exec` returns only if it failed: then go on as we are
        let _failed = cmd
            .args(args)
            .env("GLIBC_TUNABLES", "glibc.malloc.hugetlb=1")
            .env(RESTARTED, "1")
            .exec();
    }
}

/// Set in the environment of a program that [`prefer_huge_pages`]
/// restarted (and so inherited by its children).
const RESTARTED: &str = "CBDO_RESTARTED_FOR_HUGE_PAGES";

/// Whether this program was restarted by [`prefer_huge_pages`] (so that
/// `GLIBC_TUNABLES` is its setting, not the user's): a program that runs
/// other tools, as the benchmark harness runs scipy, can then give them
/// the user's environment.
pub fn restarted_for_huge_pages() -> bool {
    std::env::var_os(RESTARTED).is_some()
}
