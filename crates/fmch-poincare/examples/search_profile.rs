//! Where the time of the sweep's gait search goes: the search of the sweep
//! bench's box (`crates/fmch-sweep/benches/sweep.rs`: psi0 in {0, 0.05},
//! k_n 10 values in [10, 40], mu 5 in [0.2, 0.4], c 4 in [0.1, 0.5], speed
//! 10 in [0.5, 1.3]; 4000 points), each speed row warm-started from the
//! previous point's gait as a sweep chunk is, without the flood fill. Prints
//! the work by stage of the search (map evaluations, Jacobians, walker
//! steps, right-hand sides), split by points with and without a gait.
//!
//! ```sh
//! cargo run --release -p fmch-poincare --example search_profile [stride]
//! ```
//!
//! `stride` > 1 takes every stride-th speed row only (a quick look).

use fmch_model::{Params, SectionState};
use fmch_poincare::{Formulation, STAGES, SearchOptions, SeedSource, Solver, StageWork, search_gaits};
use std::time::Instant;

fn lin(a: f64, b: f64, n: usize, i: usize) -> f64 {
    a + (b - a) * i as f64 / (n - 1) as f64
}

fn main() {
    let stride: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(1);
    let anatomy = std::env::args().nth(2).is_some_and(|a| a == "anatomy");
    let mut runs: Vec<(String, Vec<f64>, u64)> = Vec::new();
    let mut opts = SearchOptions::default();
    if let Some(w) = std::env::var("WALK_RTOL").ok().and_then(|v| v.parse().ok()) {
        opts.fixed_point.walk_rtol = w;
    }
    if let Some(w) = std::env::var("SCREEN_RTOL").ok().and_then(|v| v.parse().ok()) {
        opts.screen_rtol = w;
    }
    if let Some(w) = std::env::var("GRID_RTOL").ok().and_then(|v| v.parse().ok()) {
        opts.grid_rtol = w;
    }
    // [found, not found] x stage.
    let mut work = [[StageWork::default(); 7]; 2];
    let mut points = [0u64; 2];
    let mut seconds = [0.0f64; 2];
    let mut gaits = 0usize;
    let mut row = 0usize;
    let mut check = 0.0;
    for psi0 in [0.0, 0.05] {
        for ik in 0..10 {
            for im in 0..5 {
                for ic in 0..4 {
                    row += 1;
                    if !row.is_multiple_of(stride) {
                        continue;
                    }
                    let p = Params {
                        psi0,
                        k_n: lin(10.0, 40.0, 10, ik),
                        mu: lin(0.2, 0.4, 5, im),
                        c: lin(0.1, 0.5, 4, ic),
                        ..Params::default()
                    };
                    let mut last: Option<(SectionState, Formulation)> = None;
                    for iv in 0..10 {
                        let v = lin(0.5, 1.3, 10, iv);
                        let seeds: Vec<(SeedSource, SectionState)> = match last {
                            Some((z, Formulation::Family)) => {
                                vec![(SeedSource::Neighbour, SectionState { vx: v, ..z })]
                            }
                            Some((z, Formulation::Isolated)) => vec![(SeedSource::Neighbour, z)],
                            None => vec![],
                        };
                        let t0 = Instant::now();
                        let s = search_gaits(&p, v, &seeds, &opts).expect("valid parameters");
                        let k = usize::from(s.gaits.is_empty());
                        seconds[k] += t0.elapsed().as_secs_f64();
                        points[k] += 1;
                        gaits += s.gaits.len();
                        for (w, st) in work[k].iter_mut().zip(&s.profile) {
                            w.add(st);
                        }
                        let f = s.gaits.iter().find(|g| g.source == SeedSource::Neighbour).or(s.gaits.first());
                        last = f.map(|g| (g.fixed_point.z, g.fixed_point.formulation));
                        check += f.map_or(0.0, |g| g.fixed_point.max_nontrivial);
                        if anatomy {
                            grid_anatomy(&p, v, &opts, &mut runs);
                        }
                    }
                }
            }
        }
    }
    if anatomy {
        print_anatomy(&runs);
    }
    println!("{} points with a gait ({gaits} gaits), {} without; checksum {check:.9e}", points[0], points[1]);
    for (k, name) in ["with a gait", "without a gait"].iter().enumerate() {
        let total: u64 = work[k].iter().map(|w| w.rhs).sum();
        println!(
            "\n{name}: {} points, {:.2} s ({:.0} us/point), {} rhs ({:.0}/point)",
            points[k],
            seconds[k],
            1e6 * seconds[k] / points[k].max(1) as f64,
            total,
            total as f64 / points[k].max(1) as f64
        );
        println!("  stage        plain/pt  variational/pt (mult.)  walker/pt  descr/pt    rhs/pt  share");
        for (st, w) in STAGES.iter().zip(&work[k]) {
            let n = points[k].max(1) as f64;
            println!(
                "  {st:<11} {:>9.2} {:>10.2} ({:>5.2}) {:>14.2} {:>9.2} {:>9.0} {:>5.1} %",
                w.plain as f64 / n,
                w.variational as f64 / n,
                w.multiplier_jacobians as f64 / n,
                w.walker as f64 / n,
                w.descriptor_steps as f64 / n,
                w.rhs as f64 / n,
                100.0 * w.rhs as f64 / total.max(1) as f64
            );
        }
    }
}

/// The grid stage's Newton starts replayed (without the stop at a stable
/// gait or at known gaits): status, residual history, right-hand sides.
fn grid_anatomy(p: &Params, v: f64, opts: &SearchOptions, runs: &mut Vec<(String, Vec<f64>, u64)>) {
    use fmch_poincare::fixed_point::{max_abs, newton_abandoning};
    let mut solver = Solver::new(p, &opts.fixed_point).expect("valid");
    let mut screened = Vec::new();
    for (k, z) in opts.grid.states(p.l0, v).iter().enumerate() {
        if let Ok(n) = solver.walk_step(z) {
            let r: [f64; 5] = std::array::from_fn(|i| n.to_array()[i] - z.to_array()[i]);
            screened.push((max_abs(&r), k, *z));
        }
    }
    screened.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let n = if solver.formulation == Formulation::Family { opts.grid_starts } else { opts.grid_starts_isolated };
    let mut loose = opts.fixed_point;
    loose.tol = loose.tol.max(100.0 * loose.walk_rtol);
    loose.max_iter = opts.grid_max_iter;
    for &(_, _, z) in screened.iter().take(n) {
        let mut z = z.to_array();
        if solver.formulation == Formulation::Family {
            z[1] = v;
        }
        let r0 = solver.walker.stats.rhs_evals;
        let run = newton_abandoning(&mut solver.walker, z, solver.formulation, &loose, Some(opts.grid_abandon), &[]);
        runs.push((run.status.name().to_string(), run.history, solver.walker.stats.rhs_evals - r0));
    }
}

fn print_anatomy(runs: &[(String, Vec<f64>, u64)]) {
    let mut by: std::collections::BTreeMap<&str, (u64, u64, Vec<usize>)> = Default::default();
    for (st, h, rhs) in runs {
        let e = by.entry(st.as_str()).or_default();
        e.0 += 1;
        e.1 += rhs;
        e.2.push(h.len());
    }
    println!("grid starts replayed: {}", runs.len());
    for (st, (n, rhs, lens)) in &by {
        let mean_len = lens.iter().sum::<usize>() as f64 / *n as f64;
        println!(
            "  {st:<20} {n:>6} starts, {:>8.0} rhs/start, {rhs:>10} rhs, mean history {mean_len:.1}",
            *rhs as f64 / *n as f64
        );
    }
    // Converged runs: the largest residual at iterate k among those that converged.
    for k in 0..8 {
        let worst = runs
            .iter()
            .filter(|(st, _, _)| st == "converged")
            .filter_map(|(_, h, _)| h.get(k))
            .fold(0.0f64, |a, &b| a.max(b));
        let conv_ge = runs.iter().filter(|(st, h, _)| st == "converged" && h.len() > k).count();
        let failing_above: usize =
            runs.iter().filter(|(st, h, _)| st != "converged" && h.get(k).is_some_and(|&r| r > worst)).count();
        println!(
            "  iterate {k}: converged runs still going {conv_ge}, worst residual {worst:.3e}; non-converged runs above it {failing_above}"
        );
    }
}
