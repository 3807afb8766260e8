//! The error of the step metrics' quadrature and peak location alone: walks
//! of `N` steps (default 30) of four models at rtol = atol = 1e-8 (DOP853,
//! `fmch simulate`'s default), and on the very same integration steps a
//! brute-force reference (every quantity sampled every 10 us of the dense
//! output, peaks refined by the parabola through the largest sample and its
//! neighbours, works by the composite 3-point Gauss–Legendre rule on 10 us
//! pieces cut at the power's sign changes by bisection). Both see the same
//! trajectory, so the differences are the metrics' own error, not the
//! integrator's. Prints the largest relative error of each peak and the
//! largest absolute error of each work, and with `--dump` every step's
//! metrics to full precision (for comparing two builds).
//!
//! ```sh
//! cargo run --release -p fmch-model --example metrics_accuracy -- 30
//! ```

use fmch_model::{
    Body, HipKind, Model, Params, Phase, SectionState, Segment, SimOptions, StepContext, StepMetrics, WalkObserver,
    walk,
};

/// The reference of one walk: per step, the 8 peaks (as in `peaks`) and the
/// positive and negative works.
struct BruteForce {
    model: Model,
    step: usize,
    samples: Vec<Vec<f64>>,
    best: [f64; 8],
    positive: f64,
    negative: f64,
    done: Vec<([f64; 8], f64, f64)>,
}

const H: f64 = 1e-5;

impl BruteForce {
    fn new(model: Model) -> Self {
        Self {
            model,
            step: 0,
            samples: vec![vec![]; 8],
            best: [f64::NEG_INFINITY; 8],
            positive: 0.0,
            negative: 0.0,
            done: vec![],
        }
    }
    fn values(&self, feet: [Option<f64>; 2], q: &Body<f64>) -> ([f64; 8], f64) {
        let mut v = [f64::NEG_INFINITY; 8];
        let (mut gy, mut tau, mut power) = (0.0, 0.0, 0.0);
        for (i, foot) in feet.iter().enumerate() {
            let Some(foot) = *foot else { continue };
            let leg = self.model.leg(q, foot);
            power += self.model.hip_power(q, &leg, foot);
            gy += leg.grf.y;
            tau += leg.tau;
            v[i] = leg.f;
            v[3 + i] = leg.tau.abs();
        }
        (v[2], v[5], v[6], v[7]) = (gy, tau.abs(), -q.phi, q.phi);
        (v, power)
    }
    fn flush(&mut self) {
        for (k, s) in self.samples.iter_mut().enumerate() {
            for i in 0..s.len() {
                let mut peak = s[i];
                if i > 0 && i + 1 < s.len() && s[i] >= s[i - 1] && s[i] >= s[i + 1] {
                    let (fa, fm, fb) = (s[i - 1], s[i], s[i + 1]);
                    let curv = fa - 2.0 * fm + fb;
                    if curv < 0.0 {
                        peak = fm - 0.125 * (fb - fa) * (fb - fa) / curv;
                    }
                }
                self.best[k] = self.best[k].max(peak);
            }
            s.clear();
        }
    }
    fn end_step(&mut self) {
        self.flush();
        let b = self.best;
        self.done.push(([b[0], b[1], b[2], b[3], b[4], b[5], -b[6], b[7]], self.positive, self.negative));
        self.best = [f64::NEG_INFINITY; 8];
        self.positive = 0.0;
        self.negative = 0.0;
    }
}

impl WalkObserver for BruteForce {
    fn phase_start(&mut self, ctx: &StepContext, _: Phase, _: [Option<f64>; 2], _: f64, _: &Body<f64>) {
        if ctx.index != self.step {
            self.end_step();
            self.step = ctx.index;
        }
        self.flush();
    }
    fn segment(&mut self, _: &StepContext, _: Phase, feet: [Option<f64>; 2], seg: &Segment<6>) {
        let n = ((seg.t_end - seg.t0) / H).ceil().max(1.0) as usize;
        let h = (seg.t_end - seg.t0) / n as f64;
        let first = usize::from(!self.samples[0].is_empty());
        for j in first..=n {
            let v = self.values(feet, &seg.eval(seg.t0 + j as f64 * h).into()).0;
            for (s, x) in self.samples.iter_mut().zip(v) {
                s.push(x);
            }
        }
        let p = |t: f64| self.values(feet, &seg.eval(t).into()).1;
        let gl3 = [(0.112_701_665_379_258_3, 5.0 / 18.0), (0.5, 8.0 / 18.0), (0.887_298_334_620_741_7, 5.0 / 18.0)];
        let rule = |a: f64, b: f64| gl3.iter().map(|(x, w)| w * p(a + x * (b - a))).sum::<f64>() * (b - a);
        let (mut pos, mut neg) = (0.0, 0.0);
        for j in 0..n {
            let (a, b) = (seg.t0 + j as f64 * h, seg.t0 + (j + 1) as f64 * h);
            let mut cut = vec![a];
            let pa = p(a);
            if pa * p(b) < 0.0 {
                let (mut lo, mut hi) = (a, b);
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    if p(mid) * pa > 0.0 { lo = mid } else { hi = mid }
                }
                cut.push(0.5 * (lo + hi));
            }
            cut.push(b);
            for w in cut.windows(2) {
                let i = rule(w[0], w[1]);
                if i > 0.0 { pos += i } else { neg += i }
            }
        }
        self.positive += pos;
        self.negative += neg;
    }
}

fn peaks(m: &StepMetrics) -> [f64; 8] {
    [
        m.peak_force_a,
        m.peak_force_b,
        m.peak_grf_y,
        m.peak_torque_a,
        m.peak_torque_b,
        m.peak_torque_total,
        m.phi_min,
        m.phi_max,
    ]
}

const NAMES: [&str; 8] = [
    "peak_force_a",
    "peak_force_b",
    "peak_grf_y",
    "peak_torque_a",
    "peak_torque_b",
    "peak_torque_total",
    "phi_min",
    "phi_max",
];

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: usize = args.iter().find_map(|a| a.parse().ok()).unwrap_or(30);
    let dump = args.iter().any(|a| a == "--dump");
    let cases = [
        ("table2", Params::default()),
        ("c0.5-mu0.35", Params { c: 0.5, mu: 0.35, ..Params::default() }),
        ("linear", Params { hip: HipKind::Linear, k_hip: 150.0, ..Params::default() }),
        ("vpp", Params { hip: HipKind::Vpp, ..Params::default() }),
    ];
    let opts = SimOptions::with_tolerances(1e-8, 1e-8);
    for (name, params) in cases {
        let mut bf = BruteForce::new(Model::new(&params));
        let w = walk(&params, &opts, &SectionState::default(), n, &mut bf).expect("valid parameters");
        bf.end_step();
        let (mut peak_err, mut work_err, mut net_err) = ([0.0f64; 8], [0.0f64; 2], 0.0f64);
        let mut peak_at = [(0usize, 0.0f64, 0.0f64); 8];
        for (r, (pk, pos, neg)) in w.steps.iter().zip(&bf.done) {
            let m = &r.metrics;
            for (k, (x, y)) in peaks(m).into_iter().zip(pk).enumerate() {
                if y.is_finite() && *y != 0.0 {
                    let e = ((x - y) / y).abs();
                    if e > peak_err[k] {
                        peak_err[k] = e;
                        peak_at[k] = (r.index, x, *y);
                    }
                }
            }
            work_err[0] = work_err[0].max((m.hip_work_positive - pos).abs());
            work_err[1] = work_err[1].max((m.hip_work_negative - neg).abs());
            net_err = net_err.max((m.hip_work - (pos + neg)).abs());
            if dump {
                let v = serde_json_like(m);
                println!("{name} {} {v}", r.index);
            }
        }
        println!("{name}: {} steps", w.steps.len());
        for (k, e) in peak_err.iter().enumerate() {
            let (i, x, y) = peak_at[k];
            println!("  {:<18} max rel err {e:.2e} (step {i}: {x:.15e} vs reference {y:.15e})", NAMES[k]);
        }
        println!(
            "  works: positive max abs err {:.2e} J, negative {:.2e} J, net {:.2e} J",
            work_err[0], work_err[1], net_err
        );
    }
}

/// Every metric to full precision, space separated.
fn serde_json_like(m: &StepMetrics) -> String {
    let v = m.values();
    v.iter().map(|x| format!("{x:.17e}")).collect::<Vec<_>>().join(" ")
}
