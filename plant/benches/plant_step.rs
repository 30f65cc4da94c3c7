//! What the plant alone costs, apart from the nodes around it:
//! `cargo bench -p plant --bench plant_step`.
//!
//! Steps the conventional vehicle with no torque (the active one runs the
//! same equations) along the baseline track for 50 simulated seconds with
//! each integrator, and times one derivative, one geometry and its track
//! loads at a point in the curve with the outer leading flange in contact. Prints the median and
//! the spread over `REPS` repetitions (default 9).

// Tests, benchmarks and examples print to a terminal or to the test
// harness, which never goes away under them: the plain macros are fine.
#![allow(clippy::disallowed_macros)]

use plant::model::{State, Vehicle};
use plant::params::{ContactParams, Variant, VehicleParams};
use plant::sim::{Integrator, Plant};
use plant::track::{baseline_segments, Track};
use std::hint::black_box;

#[allow(clippy::disallowed_methods)] // A benchmark measures wall time.
fn time<R>(f: impl FnOnce() -> R) -> (R, f64) {
    let t0 = std::time::Instant::now();
    let r = f();
    (r, t0.elapsed().as_secs_f64())
}

fn plant(integrator: Integrator) -> Plant {
    let v = Vehicle::new(
        &VehicleParams::default(),
        &ContactParams::default(),
        Variant::Conventional,
        50.0 / 3.6,
    );
    let track = Track::new(&baseline_segments()).expect("the baseline track is valid");
    Plant::new(v, track, 0.0, State::zeros(), 1_000_000, 1, integrator)
}

/// Runs `f` (which does `calls` calls) `reps` times and prints the time
/// per call: median and range, ns. Returns the median.
fn report(what: &str, reps: usize, calls: usize, mut f: impl FnMut()) -> f64 {
    let mut v: Vec<f64> = (0..reps)
        .map(|_| time(&mut f).1 / calls as f64 * 1e9)
        .collect();
    v.sort_by(f64::total_cmp);
    let (lo, mid, hi) = (v[0], v[v.len() / 2], v[v.len() - 1]);
    print!("{what}: median {mid:.0} ns  [{lo:.0}, {hi:.0}]");
    mid
}

fn main() {
    let reps: usize = std::env::var("REPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(9);
    const TICKS: usize = 50_000;
    for integrator in Integrator::ALL {
        let what = format!("plant step ({}, 1 ms)", integrator.name());
        let tick_ns = report(&what, reps, TICKS, || {
            let mut p = plant(integrator);
            for _ in 0..TICKS {
                p.step(black_box(&[0.0; 4]));
            }
            black_box(p.state());
        });
        println!("  = {:.0}x real time", 1e6 / tick_ns);
    }

    // A state in the curve: run the plant to 25 s.
    let mut p = plant(Integrator::default());
    for _ in 0..25_000 {
        p.step(&[0.0; 4]);
    }
    let (v, x, g) = (p.vehicle().clone(), *p.state(), *p.geometry());
    let loads = v.track_loads(&g);
    let flange = p.contacts().iter().filter(|c| c.flange_n != 0.0).count();
    const N: usize = 200_000;
    let what = format!("derivatives ({flange} wheelsets on a flange)");
    report(&what, reps, N, || {
        let mut acc = State::zeros();
        for _ in 0..N {
            acc += v.derivatives_on(black_box(&x), black_box(&loads), black_box(&[0.0; 4]));
        }
        black_box(acc);
    });
    println!();
    let mut q = plant(Integrator::default());
    for _ in 0..2_000 {
        q.step(&[0.0; 4]);
    }
    let (x0, g0) = (*q.state(), *q.geometry());
    let loads0 = v.track_loads(&g0);
    report("derivatives (straight track)", reps, N, || {
        let mut acc = State::zeros();
        for _ in 0..N {
            acc += v.derivatives_on(black_box(&x0), black_box(&loads0), black_box(&[0.0; 4]));
        }
        black_box(acc);
    });
    println!();
    let track = p.track().clone();
    report("geometry (7 bodies)", reps, N, || {
        for k in 0..N {
            black_box(v.geometry(&track, black_box(350.0 + k as f64 * 1e-4)));
        }
    });
    println!();
    report("track loads (per geometry)", reps, N, || {
        for _ in 0..N {
            black_box(v.track_loads(black_box(&g)));
        }
    });
    println!();
}
