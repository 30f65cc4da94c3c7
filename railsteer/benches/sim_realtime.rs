//! How fast simulation mode runs the paper's 50 s scenario, per vehicle:
//! `cargo bench -p railsteer --bench sim_realtime`.
//!
//! Times only the stepping (plant integration and recording), as
//! `summary.json`'s `realtime_factor` does; writing CSV, plots and the digest
//! come after and are reported apart. Prints the minimum, median and maximum
//! realtime factor over the repetitions: on a noisy VM the median is the
//! figure to quote, the spread says how noisy the minute was.

// Tests, benchmarks and examples print to a terminal or to the test
// harness, which never goes away under them: the plain macros are fine.
#![allow(clippy::disallowed_macros)]

use railsteer::config::Config;
use stack::record::to_csv;
use stack::simrun;

#[allow(clippy::disallowed_methods)] // A benchmark measures wall time.
fn now() -> std::time::Instant {
    std::time::Instant::now()
}

#[allow(clippy::disallowed_methods)] // A benchmark measures wall time.
fn seconds_since(t0: std::time::Instant) -> f64 {
    t0.elapsed().as_secs_f64()
}

fn main() {
    let reps: usize = std::env::var("REPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(15);
    let cfg = Config::baseline();
    println!("simulation mode, 50 s baseline scenario, {reps} repetitions per vehicle");
    println!(
        "{:<13} {:>10} {:>10} {:>10}   {:>14}",
        "vehicle", "min", "median", "max", "csv+sha (ms)"
    );
    let only = std::env::var("VEHICLE").ok();
    for variant in [plant::Variant::Conventional, plant::Variant::Active] {
        if only.as_deref().is_some_and(|v| v != variant.name()) {
            continue;
        }
        let mut factors = Vec::with_capacity(reps);
        let mut post_ms = 0.0;
        for _ in 0..reps {
            let t0 = now();
            let out = simrun::run(&cfg, variant);
            let dt = seconds_since(t0);
            factors.push(cfg.run.duration_s / dt);
            let t1 = now();
            let csv = to_csv(&out.rows);
            let digest = railsteer::runfolder::sha256_hex(csv.as_bytes());
            post_ms += seconds_since(t1) * 1e3;
            std::hint::black_box(digest);
        }
        factors.sort_by(f64::total_cmp);
        println!(
            "{:<13} {:>9.0}x {:>9.0}x {:>9.0}x   {:>14.1}",
            variant.name(),
            factors[0],
            factors[reps / 2],
            factors[reps - 1],
            post_ms / reps as f64
        );
    }
}
