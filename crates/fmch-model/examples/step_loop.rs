//! A fixed amount of Poincaré-step work for profilers: `N` Table II steps
//! from the paper's section state at the given tolerances (default 2000,
//! rtol = atol = 1e-8), each started from the previous step's step size.
//!
//! ```sh
//! cargo build --profile profiling -p fmch-model --example step_loop
//! perf record -g target/profiling/examples/step_loop 20000 1e-8 1e-8
//! valgrind --tool=callgrind target/profiling/examples/step_loop 2000
//! ```
//!
//! Speed itself is measured by `cargo bench -p fmch-model`, not here.

use fmch_model::{Model, NoObserver, Params, SectionState, SimOptions, Stats, step};

fn main() {
    let mut args = std::env::args().skip(1);
    let mut arg = |default: f64| args.next().and_then(|a| a.parse::<f64>().ok()).unwrap_or(default);
    let n = arg(2000.0) as usize;
    let mut opts = SimOptions::with_rtol(arg(1e-8));
    opts.integrator.atol = arg(opts.integrator.rtol);
    let model = Model::new(&Params::default());
    let z = SectionState::default();
    let mut stats = Stats::default();
    let h0 = step(&model, &opts, &z, None, &mut stats, &mut NoObserver).map(|s| s.events.h_next).ok();
    let mut sum = 0.0;
    for _ in 0..n {
        if let Ok(s) = step(&model, &opts, std::hint::black_box(&z), h0, &mut stats, &mut NoObserver) {
            sum += s.next.vx;
        }
    }
    println!("{n} steps, {:.1} rhs evaluations per step, checksum {sum:.12e}", stats.rhs_evals as f64 / (n + 1) as f64);
}
