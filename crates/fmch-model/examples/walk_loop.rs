//! A fixed amount of walking work with the step metrics, for profilers: a
//! walk of `N` Table II steps (default 2000) from the paper's section state
//! at rtol = atol = 1e-8 (DOP853, `fmch simulate`'s default), the per-step
//! metrics included. Compare with `step_loop N 1e-8 1e-8 dop853`, the bare
//! Poincaré step.
//!
//! ```sh
//! cargo build --release -p fmch-model --example walk_loop
//! valgrind --tool=callgrind target/release/examples/walk_loop 2000
//! ```

use fmch_model::{NoObserver, Params, SectionState, SimOptions, walk};

fn main() {
    let n = std::env::args().nth(1).and_then(|a| a.parse::<usize>().ok()).unwrap_or(2000);
    let opts = SimOptions::with_tolerances(1e-8, 1e-8);
    let w = walk(&Params::default(), &opts, &SectionState::default(), n, &mut NoObserver).expect("valid parameters");
    let sum: f64 = w.steps.iter().map(|r| r.metrics.peak_force_a + r.metrics.hip_work_positive).sum();
    println!(
        "{} steps, {:.1} rhs evaluations per step, checksum {sum:.12e}",
        w.steps.len(),
        w.stats.rhs_evals as f64 / n as f64
    );
}
