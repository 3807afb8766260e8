//! A fixed amount of Jacobian work for profilers: `N` variational Jacobians
//! (and `N` plain maps) of the Table II step at rtol = atol = 1e-10, the
//! Newton solver's tolerance, from the paper's section state.
//!
//! ```sh
//! cargo build --profile profiling -p fmch-poincare --example jacobian_loop
//! valgrind --tool=callgrind target/profiling/examples/jacobian_loop 200
//! ```
//!
//! Speed itself is measured by `cargo bench -p fmch-poincare`, not here.

use fmch_model::{Params, SectionState, SimOptions};
use fmch_poincare::StepMap;

fn main() {
    let n: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(200);
    let plain = std::env::args().nth(2).is_some_and(|a| a == "plain");
    let mut map = StepMap::new(&Params::default(), &SimOptions::with_rtol(1e-10)).expect("Table II parameters");
    let z = SectionState::default().to_array();
    let mut sum = 0.0;
    for _ in 0..n {
        if plain {
            sum += map.eval(std::hint::black_box(&z)).map(|p| p[1]).unwrap_or(f64::NAN);
        } else {
            sum += map.jacobian_variational(std::hint::black_box(&z)).map(|(_, dp)| dp[(1, 1)]).unwrap_or(f64::NAN);
        }
    }
    println!("{n} {}, checksum {sum:.12e}", if plain { "plain maps" } else { "variational Jacobians" });
}
