//! What the plant alone costs, apart from the nodes around it:
//! `cargo bench -p plant --bench plant_step`.
//!
//! Steps the conventional vehicle with no torque (the active one runs the
//! same equations) along the baseline track for 50 simulated seconds, and
//! times one derivative, one geometry and its track loads at a point in the
//! curve with the outer leading flange in contact. Prints the median and
//! the spread over `REPS` repetitions (default 9).

use plant::model::{State, Vehicle};
use plant::params::{ContactParams, Variant, VehicleParams};
use plant::sim::Plant;
use plant::track::{baseline_segments, Track};
use std::hint::black_box;

#[allow(clippy::disallowed_methods)] // A benchmark measures wall time.
fn time<R>(f: impl FnOnce() -> R) -> (R, f64) {
    let t0 = std::time::Instant::now();
    let r = f();
    (r, t0.elapsed().as_secs_f64())
}

fn plant() -> Plant {
    let v = Vehicle::new(
        &VehicleParams::default(),
        &ContactParams::default(),
        Variant::Conventional,
        50.0 / 3.6,
    );
    let track = Track::new(&baseline_segments()).expect("the baseline track is valid");
    Plant::new(v, track, 0.0, State::zeros(), 1_000_000, 1)
}

fn median(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[0], v[v.len() / 2], v[v.len() - 1])
}

fn main() {
    let reps: usize = std::env::var("REPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(9);
    const TICKS: u64 = 50_000;
    let runs = (0..reps)
        .map(|_| {
            let mut p = plant();
            let ((), dt) = time(|| {
                for _ in 0..TICKS {
                    p.step(black_box(&[0.0; 4]));
                }
            });
            black_box(p.state());
            dt / TICKS as f64 * 1e9
        })
        .collect();
    let (lo, mid, hi) = median(runs);
    println!(
        "plant step (RK4, 1 ms): median {mid:.0} ns  [{lo:.0}, {hi:.0}]  = {:.0}x real time",
        1e6 / mid
    );

    // A state in the curve: run the plant to 25 s.
    let mut p = plant();
    for _ in 0..25_000 {
        p.step(&[0.0; 4]);
    }
    let (v, x, g) = (p.vehicle().clone(), *p.state(), *p.geometry());
    let loads = v.track_loads(&g);
    let flange = p.contacts().iter().filter(|c| c.flange_n != 0.0).count();
    const N: usize = 200_000;
    let evals = (0..reps)
        .map(|_| {
            let (_, dt) = time(|| {
                let mut acc = State::zeros();
                for _ in 0..N {
                    acc += v.derivatives_on(black_box(&x), black_box(&loads), black_box(&[0.0; 4]));
                }
                black_box(acc)
            });
            dt / N as f64 * 1e9
        })
        .collect();
    let (lo, mid, hi) = median(evals);
    println!(
        "derivatives ({flange} wheelsets on a flange): median {mid:.0} ns  [{lo:.0}, {hi:.0}]"
    );
    let track = p.track().clone();
    let geos = (0..reps)
        .map(|_| {
            let (_, dt) = time(|| {
                for k in 0..N {
                    black_box(v.geometry(&track, black_box(350.0 + k as f64 * 1e-4)));
                }
            });
            dt / N as f64 * 1e9
        })
        .collect();
    let (lo, mid, hi) = median(geos);
    println!("geometry (7 bodies): median {mid:.0} ns  [{lo:.0}, {hi:.0}]");
    let loads = (0..reps)
        .map(|_| {
            let (_, dt) = time(|| {
                for _ in 0..N {
                    black_box(v.track_loads(black_box(&g)));
                }
            });
            dt / N as f64 * 1e9
        })
        .collect();
    let (lo, mid, hi) = median(loads);
    println!("track loads (per geometry): median {mid:.0} ns  [{lo:.0}, {hi:.0}]");
}
