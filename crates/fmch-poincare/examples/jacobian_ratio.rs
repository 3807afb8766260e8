//! The variational Jacobian's cost in plain maps, with the two alternated
//! in one process: `R` rounds (default 31), each 3000 variational Jacobians
//! then 3000 plain maps of the Table II step at rtol = atol = 1e-10 (the
//! Newton solver's tolerance), from the paper's section state. Prints the
//! medians, the ratio of the medians and the quartiles of the round-by-round
//! ratios.
//!
//! Issue 10's target is a ratio (at most 2.5), and this machine's speed
//! drifts by 15% or more within minutes: criterion's `jacobian_table2_rtol1e-10`
//! cases (`cargo bench -p fmch-poincare --bench fixed_point`) time the two
//! one after the other, several seconds apart, so the ratio of their medians
//! carries that drift (2026-12-15 20:45–20:51, six runs: 2.34–2.75).
//! Alternating them round by round puts both in the same state of the
//! machine.
//!
//! ```sh
//! cargo run --release -p fmch-poincare --example jacobian_ratio [-- R]
//! ```

use fmch_model::{Params, SectionState, SimOptions};
use fmch_poincare::StepMap;
use std::hint::black_box;
use std::time::Instant;

/// Jacobians (and plain maps) per round.
const N: usize = 3000;

fn main() {
    let rounds: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).filter(|&r| r >= 1).unwrap_or(31);
    let mut map = StepMap::new(&Params::default(), &SimOptions::with_rtol(1e-10)).expect("Table II parameters");
    let z = SectionState::default().to_array();
    let (mut var, mut plain, mut ratio) = (Vec::new(), Vec::new(), Vec::new());
    let mut sink = 0.0;
    for _ in 0..rounds {
        let t = Instant::now();
        for _ in 0..N {
            sink += map.jacobian_variational(black_box(&z)).map(|(_, dp)| dp[(1, 1)]).unwrap_or(f64::NAN);
        }
        let tv = t.elapsed().as_secs_f64() / N as f64;
        let t = Instant::now();
        for _ in 0..N {
            sink += map.eval(black_box(&z)).map(|p| p[1]).unwrap_or(f64::NAN);
        }
        let tp = t.elapsed().as_secs_f64() / N as f64;
        var.push(tv);
        plain.push(tp);
        ratio.push(tv / tp);
    }
    for v in [&mut var, &mut plain, &mut ratio] {
        v.sort_by(f64::total_cmp);
    }
    let q = |v: &[f64], f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    println!(
        "{rounds} rounds of {N}: variational {:.2} us, plain map {:.2} us (medians), ratio of the medians {:.3}; \
         round ratios: quartiles {:.2} / {:.2} / {:.2}, range {:.2}..{:.2}  [checksum {sink:.6e}]",
        q(&var, 0.5) * 1e6,
        q(&plain, 0.5) * 1e6,
        q(&var, 0.5) / q(&plain, 0.5),
        q(&ratio, 0.25),
        q(&ratio, 0.5),
        q(&ratio, 0.75),
        ratio[0],
        ratio[rounds - 1]
    );
}
