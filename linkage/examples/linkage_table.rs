//! Prints the linkage over its stroke range (the paper's Fig. 4):
//! `cargo run -p linkage --example linkage_table`.

// Tests, benchmarks and examples print to a terminal or to the test
// harness, which never goes away under them: the plain macros are fine.
#![allow(clippy::disallowed_macros)]

use linkage::{Linkage, LinkageParams};

fn main() {
    let l = Linkage::new(LinkageParams::default());
    println!("stroke (mm)  theta (deg)  steering (deg)  ratio printed  ratio exact");
    for mm in (-30..=30).step_by(5) {
        let p = l.pose_at_stroke(mm as f64 * 1e-3);
        println!(
            "{:>11}  {:>11.3}  {:>14.4}  {:>13.3}  {:>11.4}",
            mm,
            p.theta_rad.to_degrees(),
            p.steering_rad.to_degrees(),
            p.force_ratio_printed,
            p.force_ratio_exact
        );
    }
}
