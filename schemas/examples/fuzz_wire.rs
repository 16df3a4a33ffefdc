//! The codec's fuzz harness from the command line:
//! `cargo run --release -p catchds-schemas --example fuzz_wire -- --cases 100000 [--seed 7]`.
//! Prints, per message type, how many mutated payloads decoded and how many were refused
//! (and why, by the first words of the error); exits 1 with the payload on a broken
//! contract (a panic, or a decoded message that does not survive re-encoding).
#![allow(clippy::unwrap_used)]

#[path = "../tests/common/mod.rs"]
mod common;

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let arg = |flag: &str, default: u64| -> u64 {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .map(|v| v.parse().unwrap_or_else(|_| panic!("{flag} {v}: give a number")))
            .unwrap_or(default)
    };
    let (cases, seed) = (arg("--cases", 10_000) as usize, arg("--seed", 1));
    // The harness catches panics; keep their messages off the terminal.
    std::panic::set_hook(Box::new(|_| {}));
    let started = std::time::Instant::now();
    match common::fuzz_all(cases, seed) {
        Ok(reports) => {
            println!(
                "{:<16} {:>9} {:>9} {:>9}  most common refusals",
                "message", "cases", "decoded", "refused"
            );
            for (name, r) in reports {
                let mut top: Vec<_> = r.reasons.iter().collect();
                top.sort_by(|a, b| b.1.cmp(a.1));
                let top: Vec<String> = top.iter().take(3).map(|(k, n)| format!("{n}× {k}…")).collect();
                println!(
                    "{name:<16} {:>9} {:>9} {:>9}  {}",
                    r.cases,
                    r.decoded,
                    r.refused,
                    top.join("; ")
                );
            }
            println!(
                "{cases} cases per message type, seed {seed}, in {:.1} s: no panic, every decoded message survives re-encoding",
                started.elapsed().as_secs_f64()
            );
            std::process::ExitCode::SUCCESS
        }
        Err(f) => {
            eprintln!("{}: {}\npayload: {}", f.message, f.what, f.payload_hex);
            std::process::ExitCode::FAILURE
        }
    }
}
