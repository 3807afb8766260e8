//! The brute-force reference for the step metrics, shared by
//! `tests/walking.rs` and `examples/metrics_accuracy.rs` (each includes
//! this file with `#[path]`): independent of the metrics' quadrature and
//! peak location, so that both check the metrics against the same thing.

use fmch_model::{Body, Model, Phase, Segment, StepContext, StepMetrics, StepObserver, WalkObserver};

/// The peak metrics of a step by name.
pub fn peaks(m: &StepMetrics) -> [(&'static str, f64); 8] {
    [
        ("peak_force_a", m.peak_force_a),
        ("peak_force_b", m.peak_force_b),
        ("peak_grf_y", m.peak_grf_y),
        ("peak_torque_a", m.peak_torque_a),
        ("peak_torque_b", m.peak_torque_b),
        ("peak_torque_total", m.peak_torque_total),
        ("phi_min", m.phi_min),
        ("phi_max", m.phi_max),
    ]
}

/// A brute-force reference for the step metrics: every quantity sampled
/// every `H` seconds of each integration step (its ends included), peaks
/// the largest sample refined by the parabola through it and its two
/// neighbours (error O(H^3)), works by the composite 3-point
/// Gauss-Legendre rule on pieces of `H` cut at the sign changes of the
/// power (bisection). Independent of the metrics' quadrature and peak
/// search; built from `Model::leg` and `Model::hip_power`.
pub struct BruteForce {
    model: Model,
    /// Per quantity, the samples of the current phase.
    samples: Vec<Vec<f64>>,
    best: [f64; 8],
    positive: f64,
    negative: f64,
}

impl BruteForce {
    const H: f64 = 1e-5;
    pub fn new(model: Model) -> Self {
        Self { model, samples: vec![vec![]; 8], best: [f64::NEG_INFINITY; 8], positive: 0.0, negative: 0.0 }
    }
    /// Peak quantities as in `peaks` (phi_min as -phi), and the power.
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
    /// The 8 peaks (as in [`peaks`]) and the positive and negative works.
    pub fn metrics(mut self) -> ([f64; 8], f64, f64) {
        self.flush();
        let b = self.best;
        ([b[0], b[1], b[2], b[3], b[4], b[5], -b[6], b[7]], self.positive, self.negative)
    }
}

impl StepObserver for BruteForce {
    fn phase_start(&mut self, _: Phase, _: [Option<f64>; 2], _: f64, _: &Body<f64>) {
        self.flush();
    }
    fn segment(&mut self, _: Phase, feet: [Option<f64>; 2], seg: &Segment<6>) {
        let n = ((seg.t_end - seg.t0) / Self::H).ceil().max(1.0) as usize;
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

/// [`BruteForce`] per step of a walk, on the walk's own integration steps.
pub struct BruteForceWalk {
    model: Model,
    step: usize,
    current: BruteForce,
    /// Per finished step, as [`BruteForce::metrics`].
    pub done: Vec<([f64; 8], f64, f64)>,
}

impl BruteForceWalk {
    pub fn new(model: Model) -> Self {
        Self { model, step: 0, current: BruteForce::new(model), done: vec![] }
    }
    /// Closes the last step (call after the walk).
    pub fn end_step(&mut self) {
        let done = std::mem::replace(&mut self.current, BruteForce::new(self.model));
        self.done.push(done.metrics());
    }
}

impl WalkObserver for BruteForceWalk {
    fn phase_start(&mut self, ctx: &StepContext, phase: Phase, feet: [Option<f64>; 2], t: f64, q: &Body<f64>) {
        if ctx.index != self.step {
            self.end_step();
            self.step = ctx.index;
        }
        self.current.phase_start(phase, feet, t, q);
    }
    fn segment(&mut self, _: &StepContext, phase: Phase, feet: [Option<f64>; 2], seg: &Segment<6>) {
        self.current.segment(phase, feet, seg);
    }
}
