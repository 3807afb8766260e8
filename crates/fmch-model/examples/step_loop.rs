//! A fixed amount of Poincaré-step work for profilers: `N` Table II steps
//! from the paper's section state at the given tolerances (default 2000,
//! rtol = atol = 1e-8) and method (`dopri5`, default, or `dop853`), each
//! started from the previous step's step size, or with `cold` as the fifth
//! argument from none (the first trial step sizes from the field, as the
//! `poincare_step_table2_cold` bench and `fmch_poincare::StepMap` do).
//!
//! ```sh
//! cargo build --profile profiling -p fmch-model --example step_loop
//! perf record -g target/profiling/examples/step_loop 20000 1e-8 1e-8 dop853
//! valgrind --tool=callgrind target/profiling/examples/step_loop 2000
//! ```
//!
//! Speed itself is measured by `cargo bench -p fmch-model`, not here;
//! `scripts/bench_scipy.py` times whole runs of this example between its
//! scipy rounds, so that the two are timed in the same state of the machine.

use fmch_model::{Method, Model, NoObserver, Params, SectionState, SimOptions, Stats, step};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |k: usize, default: f64| args.get(k).and_then(|a| a.parse::<f64>().ok()).unwrap_or(default);
    let n = arg(0, 2000.0) as usize;
    let rtol = arg(1, 1e-8);
    let mut opts = SimOptions::with_tolerances(rtol, arg(2, rtol));
    if args.get(3).is_some_and(|m| m == "dop853") {
        opts.integrator.method = Method::Dop853;
    }
    let model = Model::new(&Params::default());
    let z = SectionState::default();
    let mut stats = Stats::default();
    let h0 = step(&model, &opts, &z, None, &mut stats, &mut NoObserver).map(|s| s.events.h_next).ok();
    let h0 = if args.get(4).is_some_and(|m| m == "cold") { None } else { h0 };
    let mut sum = 0.0;
    for _ in 0..n {
        if let Ok(s) = step(&model, &opts, std::hint::black_box(&z), h0, &mut stats, &mut NoObserver) {
            sum += s.next.vx;
        }
    }
    let per = |x: u64| x as f64 / (n + 1) as f64;
    println!(
        "{n} steps, {:.1} rhs evaluations, {:.1} event evaluations, {:.1} accepted + {:.1} rejected steps per step, checksum {sum:.12e}",
        per(stats.rhs_evals),
        per(stats.event_evals),
        per(stats.accepted),
        per(stats.rejected)
    );
}
