//! `cbdo`: the command-line program of the cover-based distributed observer.

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    closed_loop::memory::prefer_huge_pages();
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::from(e.exit_code())
        }
    }
}
