//! Estimating the virtual pivot point (VPP) from single-support gait data
//! with FMCH: the paper's Sec. II-D, III-B, III-C and Appendix B.
//!
//! FMCH (eq. 12) says the hip torque is `tau = c F (psi - psi0)`, so the
//! ratio `r_F = tau / F` is a straight line in the hip angle `psi` with
//! slope `c` and zero crossing `psi0`. The estimate is:
//!
//! 1. least squares of `r_F = a + b psi` over the single-support samples:
//!    `c = b`, `psi0 = -a / b` ([`fit_line`], eq. 12);
//! 2. the distance of the pivot above the hip, from the mean leg length
//!    `l_mean` of the same samples: `r = l_mean c / (l_mean - c)` (eq. 18,
//!    the inverse of eq. 13);
//! 3. the VPP above the CoM and its angle from the trunk axis:
//!    `r_vpp = r - r_h` and `gamma = r psi0 / r_vpp` (eq. 19, the inverse
//!    of eq. 11 with the small-angle eq. 16).
//!
//! Standard errors: the usual ordinary-least-squares ones for `a` and `b`
//! (residual variance with `n - 2` degrees of freedom), and the delta
//! method (first-order propagation with the full covariance of `a` and
//! `b`) for `psi0`, `r`, `r_vpp` and `gamma`. `l_mean` and `r_h` are taken
//! as exact: `l_mean` is the mean the method prescribes (eq. 18), not a
//! parameter estimate, and `r_h` is a body measurement.
//!
//! Nothing here reads or writes files: [`Sample`]s come in, a
//! [`VppEstimate`] comes out, with a [`FitStatus`] that says when a number
//! cannot be computed (too few samples, `l_mean <= c`, ...) instead of a
//! silent NaN. Invalid input (a non-finite value, a bad option) is a
//! [`VppError`] naming the field.
//!
//! For the figures: [`grf_ray`] gives the GRF of a sample as a ray from the
//! centre of pressure in the trunk frame (Fig. 7), [`vpp_point`] the VPP in
//! that frame, and [`group_samples`] and [`segments`] split the samples by
//! group and into single-support phases (Fig. 6).
//!
//! ## Reference
//! M. A. Sharbafi and A. Seyfarth, "FMCH: a new model for human-like postural
//! control in walking", eq. 10–19 and Appendix A–B (Figs. 4–7).

use fmch_model::{Phase, TrajectoryPoint};
use std::cmp::Ordering;
use std::collections::HashMap;

/// One single-support sample of the stance leg.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time, s (only used to split single-support phases for plots).
    pub t: f64,
    /// Hip angle `psi` between the stance leg and the trunk axis, rad
    /// (`docs/model.md`: 0 when collinear, < 0 with the foot behind the
    /// hip and the trunk upright).
    pub psi: f64,
    /// Hip torque `tau` on the trunk from the stance leg, N m.
    pub tau: f64,
    /// Leg force `F` along the leg (compression positive), N.
    pub force: f64,
    /// Leg length `l` (foot or centre of pressure to hip), m.
    pub length: f64,
}

impl Sample {
    /// The fields with their names, for validation messages.
    pub fn fields(&self) -> [(&'static str, f64); 5] {
        [("t", self.t), ("psi", self.psi), ("tau", self.tau), ("force", self.force), ("length", self.length)]
    }
}

/// Invalid input to the fit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VppError {
    /// A sample has a NaN or infinite field.
    #[error("sample {index}: `{field}` = {value} is not a finite number")]
    NonFinite {
        /// Index of the sample in the slice given.
        index: usize,
        /// The field (`t`, `psi`, `tau`, `force`, `length`).
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// A sample has a leg length that is not positive.
    #[error("sample {index}: `length` = {value} m; must be > 0")]
    NonPositiveLength {
        /// Index of the sample.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// An option is out of range.
    #[error("option `{name}` = {value}: must be {allowed}")]
    BadOption {
        /// The option.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The allowed range.
        allowed: &'static str,
    },
}

/// Which samples have too small a leg force to divide by.
///
/// `tau / F` is undefined at `F = 0` and noise-dominated near it (at
/// touchdown and takeoff of measured data); samples with `F` below the
/// floor are left out of the fit and counted ([`VppEstimate::n_low_force`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ForceFloor {
    /// A fraction (in [0, 1)) of the median leg force of the group's samples.
    FractionOfMedian(f64),
    /// An absolute floor, N (>= 0).
    Absolute(f64),
}

impl Default for ForceFloor {
    /// 5 % of the median leg force.
    fn default() -> Self {
        ForceFloor::FractionOfMedian(0.05)
    }
}

/// Options of the estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VppOptions {
    /// Hip distance below the CoM `r_h`, m, finite and >= 0 (eq. 19:
    /// `r_vpp = r - r_h`); the paper's Table I has 0.1 m.
    pub r_h: f64,
    /// Samples below this leg force are left out.
    pub force_floor: ForceFloor,
}

impl Default for VppOptions {
    fn default() -> Self {
        Self { r_h: 0.1, force_floor: ForceFloor::default() }
    }
}

impl VppOptions {
    /// Checks the options' ranges.
    pub fn validate(&self) -> Result<(), VppError> {
        if !(self.r_h.is_finite() && self.r_h >= 0.0) {
            return Err(VppError::BadOption { name: "r_h", value: self.r_h, allowed: "finite and >= 0 (m)" });
        }
        match self.force_floor {
            ForceFloor::FractionOfMedian(f) if !(f.is_finite() && (0.0..1.0).contains(&f)) => {
                Err(VppError::BadOption { name: "force floor fraction", value: f, allowed: "in [0, 1)" })
            }
            ForceFloor::Absolute(f) if !(f.is_finite() && f >= 0.0) => {
                Err(VppError::BadOption { name: "min_force", value: f, allowed: "finite and >= 0 (N)" })
            }
            _ => Ok(()),
        }
    }
}

/// An ordinary least-squares line `y = intercept + slope x`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineFit {
    /// Number of points.
    pub n: usize,
    /// Slope `b`.
    pub slope: f64,
    /// Intercept `a`.
    pub intercept: f64,
    /// Standard error of the slope, `s / sqrt(Sxx)`.
    pub slope_se: f64,
    /// Standard error of the intercept, `s sqrt(1/n + x_mean^2 / Sxx)`.
    pub intercept_se: f64,
    /// Covariance of intercept and slope, `-x_mean s^2 / Sxx`.
    pub cov: f64,
    /// Coefficient of determination `1 - SSR / SST` (1 for a perfect line;
    /// 1 when every `y` is equal and the line fits them exactly).
    pub r2: f64,
    /// Residual standard deviation `s = sqrt(SSR / (n - 2))`.
    pub residual_sd: f64,
    /// Mean of `x`.
    pub x_mean: f64,
}

/// Why a line cannot be fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineFitError {
    /// Fewer than 3 points: no residual degree of freedom for the
    /// standard errors.
    TooFewPoints,
    /// All `x` are (numerically) equal.
    NoSpread,
}

/// The minimum number of samples of a fit: 3 (two parameters and one
/// degree of freedom for the residual variance).
pub const MIN_SAMPLES: usize = 3;

/// Fits `y = a + b x` by least squares, with the usual standard errors:
/// `s^2 = SSR / (n - 2)`, `Var(b) = s^2 / Sxx`,
/// `Var(a) = s^2 (1/n + x_mean^2 / Sxx)`, `Cov(a, b) = -x_mean s^2 / Sxx`.
/// Sums are taken about the means (two passes), which keeps them accurate
/// for data far from the origin.
pub fn fit_line(x: &[f64], y: &[f64]) -> Result<LineFit, LineFitError> {
    let n = x.len().min(y.len());
    if n < MIN_SAMPLES {
        return Err(LineFitError::TooFewPoints);
    }
    let nf = n as f64;
    let x_mean = x[..n].iter().sum::<f64>() / nf;
    let y_mean = y[..n].iter().sum::<f64>() / nf;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    let mut x_scale: f64 = 0.0;
    for (&xi, &yi) in x[..n].iter().zip(&y[..n]) {
        let (dx, dy) = (xi - x_mean, yi - y_mean);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
        x_scale = x_scale.max(xi.abs());
    }
    // The spread must be above rounding noise of the values themselves.
    if sxx.is_nan() || sxx <= nf * (1e-12 * x_scale.max(f64::MIN_POSITIVE)).powi(2) {
        return Err(LineFitError::NoSpread);
    }
    let slope = sxy / sxx;
    let intercept = y_mean - slope * x_mean;
    let ssr: f64 = x[..n]
        .iter()
        .zip(&y[..n])
        .map(|(&xi, &yi)| {
            let e = yi - intercept - slope * xi;
            e * e
        })
        .sum();
    let s2 = ssr / (nf - 2.0);
    let r2 = if syy > 0.0 { (1.0 - ssr / syy).clamp(0.0, 1.0) } else { 1.0 };
    Ok(LineFit {
        n,
        slope,
        intercept,
        slope_se: (s2 / sxx).sqrt(),
        intercept_se: (s2 * (1.0 / nf + x_mean * x_mean / sxx)).sqrt(),
        cov: -x_mean * s2 / sxx,
        r2,
        residual_sd: s2.sqrt(),
        x_mean,
    })
}

/// Why (part of) an estimate is missing or needs care. `Ok` and
/// `VppBelowCom` carry every number; the others leave the quantities that
/// cannot be computed as `None`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FitStatus {
    /// Every quantity computed.
    Ok,
    /// Fewer than [`MIN_SAMPLES`] samples with enough leg force: nothing
    /// is estimated.
    TooFewSamples {
        /// Samples used.
        n: usize,
    },
    /// The hip angle does not vary: no line.
    NoPsiSpread,
    /// The slope `c` is 0 (to rounding): `psi0 = -a / c` is undefined, and
    /// so are `r_vpp` and `gamma` (with `c = 0` the pivot is at the hip).
    ZeroSlope,
    /// `l_mean <= c`: eq. 18 has no positive pivot distance (the pivot
    /// would be at or beyond infinity); `c` and `psi0` are kept.
    GainNotBelowLegLength {
        /// The fitted gain, m.
        c: f64,
        /// The mean leg length, m.
        l_mean: f64,
    },
    /// `r_vpp` is 0 to within 1e-9 m: the VPP is at the CoM and
    /// `gamma = r psi0 / r_vpp` is undefined; `r_vpp` is kept.
    VppAtCom,
    /// `r_vpp < 0`: the pivot is below the CoM (not a VPP in the paper's
    /// sense); every number is kept, per eq. 19.
    VppBelowCom,
}

impl FitStatus {
    /// Its name in tables: `ok`, `too_few_samples`, `no_psi_spread`,
    /// `zero_slope`, `c_not_below_l_mean`, `vpp_at_com`, `vpp_below_com`.
    pub fn name(&self) -> &'static str {
        match self {
            FitStatus::Ok => "ok",
            FitStatus::TooFewSamples { .. } => "too_few_samples",
            FitStatus::NoPsiSpread => "no_psi_spread",
            FitStatus::ZeroSlope => "zero_slope",
            FitStatus::GainNotBelowLegLength { .. } => "c_not_below_l_mean",
            FitStatus::VppAtCom => "vpp_at_com",
            FitStatus::VppBelowCom => "vpp_below_com",
        }
    }

    /// A sentence saying what it means, or `None` for `Ok`.
    pub fn message(&self) -> Option<String> {
        match *self {
            FitStatus::Ok => None,
            FitStatus::TooFewSamples { n } => Some(format!(
                "{n} single-support samples with enough leg force; at least {MIN_SAMPLES} are needed for a line with standard errors"
            )),
            FitStatus::NoPsiSpread => Some("the hip angle psi does not vary: tau/F against psi has no slope".into()),
            FitStatus::ZeroSlope => {
                Some("the fitted hip gain c is 0: psi0 = -intercept/c, r_vpp and gamma are undefined".into())
            }
            FitStatus::GainNotBelowLegLength { c, l_mean } => Some(format!(
                "the fitted hip gain c = {c:.6} m is not below the mean leg length l_mean = {l_mean:.6} m: eq. 18, r = l_mean c / (l_mean - c), needs c < l_mean"
            )),
            FitStatus::VppAtCom => {
                Some("r_vpp = 0: the pivot is at the CoM and gamma = r psi0 / r_vpp is undefined".into())
            }
            FitStatus::VppBelowCom => Some(
                "r_vpp < 0: the pivot point is below the CoM (eq. 19 still applies; not a VPP above the CoM)".into(),
            ),
        }
    }

    /// Whether the quantities needed for a VPP (`r_vpp`, `gamma`) are
    /// present.
    pub fn has_vpp(&self) -> bool {
        matches!(self, FitStatus::Ok | FitStatus::VppBelowCom)
    }
}

/// A value and its standard error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The value.
    pub value: f64,
    /// Its standard error (0 for a noise-free fit).
    pub se: f64,
}

/// The FMCH fit of one group and the VPP it implies.
#[derive(Debug, Clone, PartialEq)]
pub struct VppEstimate {
    /// What could be computed.
    pub status: FitStatus,
    /// Samples used in the fit.
    pub n_samples: usize,
    /// Samples left out for a leg force below [`VppEstimate::min_force`].
    pub n_low_force: usize,
    /// The leg-force floor applied, N.
    pub min_force: f64,
    /// Mean leg length `l_mean` of the samples used (eq. 18), m.
    pub l_mean: Option<f64>,
    /// Range of `psi` of the samples used, rad.
    pub psi_range: Option<(f64, f64)>,
    /// The least-squares line of `tau / F` against `psi`.
    pub line: Option<LineFit>,
    /// Hip gain `c` (eq. 12: the slope), m.
    pub c: Option<Estimate>,
    /// Rest angle `psi0 = -a / c` (eq. 12), rad. Delta method:
    /// `Var = Var(a)/c^2 + a^2 Var(c)/c^4 - 2 a Cov(a, c)/c^3`.
    pub psi0: Option<Estimate>,
    /// Covariance of `c` and `psi0`, m rad (delta method:
    /// `-Cov(a, c)/c + a Var(c)/c^2`).
    pub cov_c_psi0: Option<f64>,
    /// Pivot distance above the hip `r = l_mean c / (l_mean - c)` (eq. 18), m.
    /// Delta method: `dr/dc = l_mean^2 / (l_mean - c)^2`.
    pub r: Option<Estimate>,
    /// VPP distance above the CoM `r_vpp = r - r_h` (eq. 19), m; same
    /// standard error as `r` (`r_h` is exact).
    pub r_vpp: Option<Estimate>,
    /// VPP angle from the trunk axis `gamma = r psi0 / r_vpp` (eq. 19), rad.
    /// Delta method in `(c, psi0)` with their covariance:
    /// `dgamma/dpsi0 = r / r_vpp`,
    /// `dgamma/dc = -psi0 r_h / r_vpp^2 * dr/dc`.
    pub gamma: Option<Estimate>,
    /// `r_h` used, m.
    pub r_h: f64,
}

impl VppEstimate {
    /// The hip torque FMCH predicts for a sample, `c F (psi - psi0)`
    /// (eq. 12), N m; `None` without a fit.
    pub fn predicted_torque(&self, s: &Sample) -> Option<f64> {
        let (c, psi0) = (self.c?.value, self.psi0?.value);
        Some(c * s.force * (s.psi - psi0))
    }

    /// The estimated VPP in the trunk frame ([`vpp_point`]), m.
    pub fn vpp_point(&self) -> Option<(f64, f64)> {
        Some(vpp_point(self.r_vpp?.value, self.gamma?.value))
    }
}

/// Checks that every sample is finite with a positive leg length.
pub fn validate_samples(samples: &[Sample]) -> Result<(), VppError> {
    for (index, s) in samples.iter().enumerate() {
        for (field, value) in s.fields() {
            if !value.is_finite() {
                return Err(VppError::NonFinite { index, field, value });
            }
        }
        if s.length <= 0.0 {
            return Err(VppError::NonPositiveLength { index, value: s.length });
        }
    }
    Ok(())
}

/// The median of finite values (`None` when empty).
fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    Some(if v.len() % 2 == 1 { v[m] } else { 0.5 * (v[m - 1] + v[m]) })
}

/// The leg-force floor for these samples, N.
pub fn min_force(samples: &[Sample], floor: ForceFloor) -> f64 {
    match floor {
        ForceFloor::Absolute(f) => f,
        ForceFloor::FractionOfMedian(frac) => {
            frac * median(samples.iter().map(|s| s.force).collect()).unwrap_or(0.0).max(0.0)
        }
    }
}

/// Estimates FMCH's `c` and `psi0` and the VPP from one group's
/// single-support samples (module docs: eq. 12, 18, 19 and the delta
/// method). Samples with a leg force below the floor (and every sample
/// with `F <= 0`) are left out and counted.
pub fn estimate_vpp(samples: &[Sample], opts: &VppOptions) -> Result<VppEstimate, VppError> {
    opts.validate()?;
    validate_samples(samples)?;
    let floor = min_force(samples, opts.force_floor);
    let used: Vec<&Sample> = samples.iter().filter(|s| s.force > 0.0 && s.force >= floor).collect();
    let mut est = VppEstimate {
        status: FitStatus::Ok,
        n_samples: used.len(),
        n_low_force: samples.len() - used.len(),
        min_force: floor,
        l_mean: None,
        psi_range: None,
        line: None,
        c: None,
        psi0: None,
        cov_c_psi0: None,
        r: None,
        r_vpp: None,
        gamma: None,
        r_h: opts.r_h,
    };
    if !used.is_empty() {
        let n = used.len() as f64;
        est.l_mean = Some(used.iter().map(|s| s.length).sum::<f64>() / n);
        let lo = used.iter().map(|s| s.psi).fold(f64::INFINITY, f64::min);
        let hi = used.iter().map(|s| s.psi).fold(f64::NEG_INFINITY, f64::max);
        est.psi_range = Some((lo, hi));
    }
    let psi: Vec<f64> = used.iter().map(|s| s.psi).collect();
    // eq. 12: r_F = tau / F = c psi - c psi0.
    let ratio: Vec<f64> = used.iter().map(|s| s.tau / s.force).collect();
    let line = match fit_line(&psi, &ratio) {
        Ok(l) => l,
        Err(LineFitError::TooFewPoints) => {
            est.status = FitStatus::TooFewSamples { n: used.len() };
            return Ok(est);
        }
        Err(LineFitError::NoSpread) => {
            est.status = FitStatus::NoPsiSpread;
            return Ok(est);
        }
    };
    est.line = Some(line);
    let (a, b) = (line.intercept, line.slope);
    let (var_a, var_b, cov_ab) = (line.intercept_se.powi(2), line.slope_se.powi(2), line.cov);
    est.c = Some(Estimate { value: b, se: line.slope_se });
    // A slope within rounding of 0 relative to the ratio's size.
    let ratio_scale = ratio.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let psi_scale = psi.iter().fold(0.0_f64, |m, v| m.max(v.abs())).max(f64::MIN_POSITIVE);
    if b == 0.0 || b.abs() * psi_scale <= 1e-14 * ratio_scale {
        est.status = FitStatus::ZeroSlope;
        return Ok(est);
    }
    let psi0 = -a / b;
    // Delta method for psi0 = -a/b: gradient (d/da, d/db) = (-1/b, a/b^2).
    let (ga, gb) = (-1.0 / b, a / (b * b));
    let var_psi0 = ga * ga * var_a + gb * gb * var_b + 2.0 * ga * gb * cov_ab;
    // Cov(c, psi0) = Cov(b, -a/b) = ga Cov(a, b) + gb Var(b).
    let cov_c_psi0 = ga * cov_ab + gb * var_b;
    est.psi0 = Some(Estimate { value: psi0, se: var_psi0.max(0.0).sqrt() });
    est.cov_c_psi0 = Some(cov_c_psi0);

    let l = est.l_mean.unwrap_or(f64::NAN);
    if l <= b {
        est.status = FitStatus::GainNotBelowLegLength { c: b, l_mean: l };
        return Ok(est);
    }
    // eq. 18.
    let r = l * b / (l - b);
    let dr_dc = l * l / ((l - b) * (l - b));
    let r_se = dr_dc * line.slope_se;
    est.r = Some(Estimate { value: r, se: r_se });
    // eq. 19.
    let r_vpp = r - opts.r_h;
    est.r_vpp = Some(Estimate { value: r_vpp, se: r_se });
    if r_vpp.abs() < 1e-9 {
        est.status = FitStatus::VppAtCom;
        return Ok(est);
    }
    let gamma = r * psi0 / r_vpp;
    let dg_dpsi0 = r / r_vpp;
    let dg_dc = -psi0 * opts.r_h / (r_vpp * r_vpp) * dr_dc;
    let var_gamma =
        dg_dc * dg_dc * var_b + dg_dpsi0 * dg_dpsi0 * var_psi0.max(0.0) + 2.0 * dg_dc * dg_dpsi0 * cov_c_psi0;
    est.gamma = Some(Estimate { value: gamma, se: var_gamma.max(0.0).sqrt() });
    if r_vpp < 0.0 {
        est.status = FitStatus::VppBelowCom;
    }
    Ok(est)
}

/// The FMCH parameters that approximate a VPP (the forward direction,
/// Appendix A): `r = r_vpp + r_h` (eq. 16), `c = l r / (l + r)` (eq. 13)
/// and `psi0 = r_vpp gamma / r` (eq. 11). Returns `(c, psi0)`;
/// [`estimate_vpp`] inverts it exactly for noise-free FMCH data.
pub fn fmch_for_vpp(r_vpp: f64, gamma: f64, r_h: f64, l_mean: f64) -> (f64, f64) {
    let r = r_vpp + r_h;
    (l_mean * r / (l_mean + r), r_vpp * gamma / r)
}

/// The VPP in the trunk frame: origin at the CoM, `y` up the trunk axis
/// (from hip to CoM), `x` forward (perpendicular, in the walking
/// direction when upright). With `docs/model.md`'s eq. 10 and angles
/// counter-clockwise, the VPP is at `(-r_vpp sin gamma, r_vpp cos gamma)`:
/// a positive `gamma` puts it behind the trunk axis.
pub fn vpp_point(r_vpp: f64, gamma: f64) -> (f64, f64) {
    (-r_vpp * gamma.sin(), r_vpp * gamma.cos())
}

/// A sample's ground reaction force in the trunk frame of [`vpp_point`]:
/// `(cop, direction)`, the centre of pressure (foot) and the GRF vector
/// (N). Only the leg's length, angle, force and torque are needed: the hip
/// is at `(0, -r_h)`, the leg from foot to hip is `l e_l` with
/// `e_l = (-sin psi, cos psi)`, so the foot is at
/// `(l sin psi, -r_h - l cos psi)`; a massless leg passes the force `F`
/// along itself and `tau / l` across it (eq. 2, 5 rotated into the trunk
/// frame): `GRF = F e_l + (tau / l) (cos psi, sin psi)`. For the VPP
/// controller (eq. 10) every such ray passes through [`vpp_point`].
pub fn grf_ray(s: &Sample, r_h: f64) -> ((f64, f64), (f64, f64)) {
    let (sp, cp) = s.psi.sin_cos();
    let cop = (s.length * sp, -r_h - s.length * cp);
    let q = s.tau / s.length;
    let dir = (-s.force * sp + q * cp, s.force * cp + q * sp);
    (cop, dir)
}

/// A group: its key values (one per grouping column) and the indices of
/// its samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// The values of the grouping columns.
    pub key: Vec<String>,
    /// Indices into the sample list, in input order.
    pub indices: Vec<usize>,
}

fn key_cmp(a: &str, b: &str) -> Ordering {
    match (a.trim().parse::<f64>(), b.trim().parse::<f64>()) {
        (Ok(x), Ok(y)) => x.total_cmp(&y).then_with(|| a.cmp(b)),
        (Ok(_), Err(_)) => Ordering::Less,
        (Err(_), Ok(_)) => Ordering::Greater,
        (Err(_), Err(_)) => a.cmp(b),
    }
}

/// Groups samples by their keys (one key tuple per sample), sorted by key:
/// numbers numerically (`0.5 < 1 < 1.25`), text lexicographically after
/// the numbers, column by column.
pub fn group_samples(keys: &[Vec<String>]) -> Vec<Group> {
    let mut map: HashMap<&[String], usize> = HashMap::new();
    let mut groups: Vec<Group> = Vec::new();
    for (i, k) in keys.iter().enumerate() {
        let g = *map.entry(k.as_slice()).or_insert_with(|| {
            groups.push(Group { key: k.clone(), indices: Vec::new() });
            groups.len() - 1
        });
        groups[g].indices.push(i);
    }
    groups.sort_by(|a, b| {
        a.key.iter().zip(&b.key).map(|(x, y)| key_cmp(x, y)).find(|o| o.is_ne()).unwrap_or(Ordering::Equal)
    });
    groups
}

/// Splits samples in time order into single-support phases: a new phase
/// starts where the segment label changes, where time does not increase,
/// or where the time step exceeds 5 times the median time step. Returns
/// the index ranges.
pub fn segments(t: &[f64], labels: Option<&[i64]>) -> Vec<std::ops::Range<usize>> {
    if t.is_empty() {
        return Vec::new();
    }
    let dts: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.0).collect();
    let gap = median(dts).map_or(f64::INFINITY, |m| 5.0 * m);
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..t.len() {
        let dt = t[i] - t[i - 1];
        let new_label = labels.is_some_and(|l| l[i] != l[i - 1]);
        if new_label || dt < 0.0 || (dt == 0.0 && labels.is_none()) || dt > gap {
            out.push(start..i);
            start = i;
        }
    }
    out.push(start..t.len());
    out
}

/// One leg of one row of a walk's trajectory (the columns `leg{1,2}_*`
/// of `fmch simulate --out`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegRow {
    /// On the ground.
    pub contact: bool,
    /// Hip angle, rad.
    pub psi: f64,
    /// Hip torque on the trunk, N m.
    pub torque: f64,
    /// Leg force, N.
    pub force: f64,
    /// Leg length, m.
    pub length: f64,
}

/// One row of a walk's trajectory, as far as the fit needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryRow {
    /// Time, s.
    pub t: f64,
    /// Phase of the step.
    pub phase: Phase,
    /// Legs 1 and 2.
    pub legs: [LegRow; 2],
}

impl From<&TrajectoryPoint> for TrajectoryRow {
    fn from(p: &TrajectoryPoint) -> Self {
        let leg = |l: &fmch_model::LegSample| LegRow {
            contact: l.contact,
            psi: l.psi,
            torque: l.torque,
            force: l.force,
            length: l.length,
        };
        TrajectoryRow { t: p.t, phase: p.phase, legs: [leg(&p.legs[0]), leg(&p.legs[1])] }
    }
}

/// A single-support sample of a trajectory, with where it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StanceSample {
    /// The stance leg's sample.
    pub sample: Sample,
    /// Index of the row it came from.
    pub row: usize,
    /// The stance leg, 0 or 1 (legs 1 and 2).
    pub leg: usize,
    /// Which single-support phase (0, 1, ... in time order).
    pub stance: usize,
    /// Whether that phase is complete: it starts at a takeoff of the other
    /// leg and ends at its touchdown (the first and last phases of a walk,
    /// which start or end at mid-stance, are not).
    pub complete: bool,
}

/// A single-support row of a trajectory without exactly one leg on the
/// ground.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("trajectory row {row} is in single support with {legs} legs on the ground (expected 1)")]
pub struct StanceLegError {
    /// The row.
    pub row: usize,
    /// Legs in contact.
    pub legs: usize,
}

/// The stance leg's samples of the single-support rows of a trajectory
/// (phases `single_support_a` and `single_support_b`). A row repeating the
/// previous sample (same time, same stance leg: the trajectory table
/// writes every phase boundary twice) is skipped. One single-support phase
/// on a leg is `single_support_b` of a step followed by `single_support_a`
/// of the next.
pub fn stance_samples(rows: &[TrajectoryRow]) -> Result<Vec<StanceSample>, StanceLegError> {
    let mut out: Vec<StanceSample> = Vec::new();
    // (first row's phase, last row's phase) of each stance phase.
    let mut bounds: Vec<(Phase, Phase)> = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        if r.phase == Phase::DoubleSupport {
            continue;
        }
        let on: Vec<usize> = (0..2).filter(|&k| r.legs[k].contact).collect();
        let [leg] = on[..] else { return Err(StanceLegError { row: i, legs: on.len() }) };
        let l = &r.legs[leg];
        let sample = Sample { t: r.t, psi: l.psi, tau: l.torque, force: l.force, length: l.length };
        let prev = out.last().copied();
        if prev.is_some_and(|p| p.leg == leg && p.sample.t == r.t) {
            continue;
        }
        // A new stance phase after double support or a change of leg.
        let new = match prev {
            None => true,
            Some(p) => p.leg != leg || rows[p.row + 1..i].iter().any(|q| q.phase == Phase::DoubleSupport),
        };
        if new {
            bounds.push((r.phase, r.phase));
        } else if let Some(b) = bounds.last_mut() {
            b.1 = r.phase;
        }
        out.push(StanceSample { sample, row: i, leg, stance: bounds.len() - 1, complete: false });
    }
    for s in &mut out {
        let (first, last) = bounds[s.stance];
        s.complete = first == Phase::SingleSupportB && last == Phase::SingleSupportA;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fmch_samples(c: f64, psi0: f64, lengths: impl Fn(f64) -> f64, n: usize) -> Vec<Sample> {
        (0..n)
            .map(|i| {
                let psi = -0.3 + 0.6 * i as f64 / (n - 1) as f64;
                let force = 600.0 + 200.0 * (3.0 * psi).cos();
                Sample { t: i as f64 * 1e-3, psi, tau: c * force * (psi - psi0), force, length: lengths(psi) }
            })
            .collect()
    }

    #[test]
    fn an_exact_line_is_recovered_with_zero_errors() {
        // Analytic: y = -0.012 + 0.3 x has slope 0.3, intercept -0.012, no
        // residual, so every standard error is 0 and r2 = 1.
        let x: Vec<f64> = (0..11).map(|i| -0.25 + 0.05 * i as f64).collect();
        let y: Vec<f64> = x.iter().map(|x| -0.012 + 0.3 * x).collect();
        let f = fit_line(&x, &y).unwrap();
        assert!((f.slope - 0.3).abs() < 1e-14, "{}", f.slope);
        assert!((f.intercept + 0.012).abs() < 1e-15, "{}", f.intercept);
        assert!(f.slope_se < 1e-14 && f.intercept_se < 1e-14, "{f:?}");
        assert!((f.r2 - 1.0).abs() < 1e-14);
    }

    #[test]
    fn standard_errors_match_the_analytic_values_for_a_known_residual() {
        // x = -2..2 and residuals e = d (1, -2, 0, 2, -1): e sums to 0 and
        // is orthogonal to x, so OLS returns the true line exactly, and
        // SSR = 10 d^2, s^2 = 10 d^2 / 3, Sxx = 10, x_mean = 0:
        // SE(b) = sqrt(s^2 / Sxx) = d / sqrt(3),
        // SE(a) = sqrt(s^2 / n) = d sqrt(2/3), Cov(a, b) = 0.
        let d = 0.01;
        let x = [-2.0, -1.0, 0.0, 1.0, 2.0];
        let e = [d, -2.0 * d, 0.0, 2.0 * d, -d];
        let y: Vec<f64> = x.iter().zip(e).map(|(x, e)| 0.5 + 0.25 * x + e).collect();
        let f = fit_line(&x, &y).unwrap();
        assert!((f.slope - 0.25).abs() < 1e-15 && (f.intercept - 0.5).abs() < 1e-15, "{f:?}");
        assert!((f.slope_se - d / 3f64.sqrt()).abs() < 1e-15, "{}", f.slope_se);
        assert!((f.intercept_se - d * (2.0f64 / 3.0).sqrt()).abs() < 1e-15, "{}", f.intercept_se);
        assert!(f.cov.abs() < 1e-18);
        // r2 = 1 - SSR/SST, SST = 0.25^2 Sxx + SSR (e orthogonal to x).
        let ssr = 10.0 * d * d;
        let r2 = 1.0 - ssr / (0.0625 * 10.0 + ssr);
        assert!((f.r2 - r2).abs() < 1e-14, "{} vs {r2}", f.r2);
    }

    #[test]
    fn too_few_points_and_no_spread_are_refused() {
        assert_eq!(fit_line(&[0.0, 1.0], &[0.0, 1.0]), Err(LineFitError::TooFewPoints));
        assert_eq!(fit_line(&[0.2; 5], &[0.0, 1.0, 2.0, 3.0, 4.0]), Err(LineFitError::NoSpread));
    }

    #[test]
    fn noise_free_fmch_data_give_c_psi0_and_the_vpp_that_eqs_11_13_map_to() {
        // Forward map (eq. 16, 13, 11) from a chosen VPP, with constant leg
        // length so that l_mean is exact; the estimate must invert it.
        let (r_vpp, gamma, r_h, l) = (0.3, 0.08, 0.1, 0.97);
        let (c, psi0) = fmch_for_vpp(r_vpp, gamma, r_h, l);
        let s = fmch_samples(c, psi0, |_| l, 200);
        let e = estimate_vpp(&s, &VppOptions { r_h, ..Default::default() }).unwrap();
        assert_eq!(e.status, FitStatus::Ok);
        assert!((e.c.unwrap().value - c).abs() < 1e-13);
        assert!((e.psi0.unwrap().value - psi0).abs() < 1e-12);
        assert!((e.r_vpp.unwrap().value - r_vpp).abs() < 1e-12, "{:?}", e.r_vpp);
        assert!((e.gamma.unwrap().value - gamma).abs() < 1e-11, "{:?}", e.gamma);
        // Noise-free: the standard errors vanish (to rounding) and r2 = 1.
        assert!(e.gamma.unwrap().se < 1e-9 && e.psi0.unwrap().se < 1e-10, "{e:?}");
        assert!(e.line.unwrap().r2 > 1.0 - 1e-12);
        assert_eq!(e.n_samples, 200);
        assert_eq!(e.n_low_force, 0);
    }

    /// SplitMix64 and Box–Muller: seeded normal noise for the Monte Carlo
    /// check (independent of the code under test).
    struct Rng(u64);
    impl Rng {
        fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        fn uniform(&mut self) -> f64 {
            ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        fn normal(&mut self) -> f64 {
            let (u, v) = (self.uniform(), self.uniform());
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        }
    }

    #[test]
    fn delta_method_errors_match_the_spread_of_repeated_noisy_fits() {
        // Independent check of the standard errors: 2000 fits of the same
        // FMCH line with fresh noise in tau/F (sigma = 2 mm); the standard
        // deviation of each estimate over the fits must match the mean
        // standard error the formulas give, within 8 % (the Monte Carlo
        // error of a standard deviation from 2000 draws is about 1.6 %, and
        // the delta method is first order).
        let (r_vpp, gamma, r_h, l) = (0.25, -0.06, 0.1, 0.98);
        let (c, psi0) = fmch_for_vpp(r_vpp, gamma, r_h, l);
        let clean = fmch_samples(c, psi0, |_| l, 60);
        let mut rng = Rng(20261214);
        let opts = VppOptions { r_h, ..Default::default() };
        let reps = 2000;
        let mut vals = vec![Vec::new(); 4];
        let mut ses = [0.0; 4];
        for _ in 0..reps {
            let noisy: Vec<Sample> =
                clean.iter().map(|s| Sample { tau: s.tau + s.force * 0.002 * rng.normal(), ..*s }).collect();
            let e = estimate_vpp(&noisy, &opts).unwrap();
            assert_eq!(e.status, FitStatus::Ok);
            for (k, q) in [e.c, e.psi0, e.r_vpp, e.gamma].into_iter().enumerate() {
                let q = q.unwrap();
                vals[k].push(q.value);
                ses[k] += q.se / reps as f64;
            }
        }
        for (k, name) in ["c", "psi0", "r_vpp", "gamma"].iter().enumerate() {
            let m = vals[k].iter().sum::<f64>() / reps as f64;
            let sd = (vals[k].iter().map(|v| (v - m).powi(2)).sum::<f64>() / (reps - 1) as f64).sqrt();
            let rel = (ses[k] - sd).abs() / sd;
            assert!(rel < 0.08, "{name}: mean SE {} against spread {sd} ({:.1} %)", ses[k], 100.0 * rel);
        }
    }

    #[test]
    fn bad_fits_are_flagged_not_numbers() {
        let opts = VppOptions::default();
        // Two samples: too few.
        let s = fmch_samples(0.26, 0.0, |_| 0.98, 2);
        let e = estimate_vpp(&s, &opts).unwrap();
        assert_eq!(e.status, FitStatus::TooFewSamples { n: 2 });
        assert!(e.c.is_none() && e.r_vpp.is_none() && e.gamma.is_none());
        // c = 1.2 m with legs of 0.98 m: eq. 18 undefined.
        let s = fmch_samples(1.2, 0.0, |_| 0.98, 20);
        let e = estimate_vpp(&s, &opts).unwrap();
        assert!(matches!(e.status, FitStatus::GainNotBelowLegLength { .. }), "{:?}", e.status);
        assert!(e.c.is_some() && e.r.is_none() && e.r_vpp.is_none() && e.gamma.is_none());
        // r = r_h exactly: VPP at the CoM (c from eq. 13 with r = r_h).
        let l = 0.98;
        let c = l * 0.1 / (l + 0.1);
        let e = estimate_vpp(&fmch_samples(c, 0.01, |_| l, 20), &opts).unwrap();
        assert_eq!(e.status, FitStatus::VppAtCom);
        assert!(e.r_vpp.is_some() && e.gamma.is_none());
        // c = 0: zero slope, no psi0.
        let e = estimate_vpp(&fmch_samples(0.0, 0.0, |_| l, 20), &opts).unwrap();
        assert_eq!(e.status, FitStatus::ZeroSlope);
        assert!(e.psi0.is_none());
        // A non-finite value is an error naming the field.
        let mut s = fmch_samples(0.26, 0.0, |_| l, 20);
        s[7].force = f64::NAN;
        let err = estimate_vpp(&s, &opts).unwrap_err();
        assert!(matches!(err, VppError::NonFinite { index: 7, field: "force", .. }), "{err}");
        // A bad r_h is an error naming it.
        let err = estimate_vpp(&fmch_samples(0.26, 0.0, |_| l, 20), &VppOptions { r_h: -1.0, ..opts }).unwrap_err();
        assert!(err.to_string().contains("r_h"), "{err}");
    }

    #[test]
    fn samples_with_small_leg_force_are_left_out_and_counted() {
        // 20 good samples and 3 at F = 1e-9 N whose tau/F would be wild.
        let mut s = fmch_samples(0.26, 0.02, |_| 0.98, 20);
        for k in 0..3 {
            s.push(Sample { t: 1.0 + k as f64, psi: 0.1, tau: 1e-3, force: 1e-9, length: 0.98 });
        }
        let e = estimate_vpp(&s, &VppOptions::default()).unwrap();
        assert_eq!((e.n_samples, e.n_low_force), (20, 3));
        assert!((e.c.unwrap().value - 0.26).abs() < 1e-12);
    }

    #[test]
    fn grf_rays_of_the_vpp_controller_pass_through_the_vpp() {
        // Independent: the torque from eq. 10 (docs/model.md form) makes the GRF
        // point at the VPP; the ray's distance from vpp_point must vanish.
        let (r_h, r_vpp, gamma) = (0.1, 0.35, 0.09);
        let (vx, vy) = vpp_point(r_vpp, gamma);
        for k in 0..21 {
            let psi = -0.35 + 0.035 * k as f64;
            let (l, f) = (0.95 + 0.002 * k as f64, 700.0);
            let tau = f * l * (r_h * psi.sin() + r_vpp * (psi - gamma).sin())
                / (l + r_h * psi.cos() + r_vpp * (psi - gamma).cos());
            let ((px, py), (dx, dy)) = grf_ray(&Sample { t: 0.0, psi, tau, force: f, length: l }, r_h);
            let dist = ((vx - px) * dy - (vy - py) * dx).abs() / dx.hypot(dy);
            assert!(dist < 1e-12, "psi {psi}: ray misses the VPP by {dist} m");
        }
    }

    #[test]
    fn groups_sort_numbers_numerically_and_segments_split_at_gaps() {
        let keys: Vec<Vec<String>> =
            ["1.25", "0.5", "b", "1", "0.5", "a"].iter().map(|k| vec![k.to_string()]).collect();
        let g = group_samples(&keys);
        let names: Vec<&str> = g.iter().map(|g| g.key[0].as_str()).collect();
        assert_eq!(names, ["0.5", "1", "1.25", "a", "b"]);
        assert_eq!(g[0].indices, [1, 4]);
        let t = [0.0, 0.01, 0.02, 0.03, 0.5, 0.51, 0.52, 0.1, 0.11];
        assert_eq!(segments(&t, None), vec![0..4, 4..7, 7..9]);
        let labels = [0, 0, 1, 1, 1, 1, 1, 2, 2];
        assert_eq!(segments(&t[..7], Some(&labels[..7])), vec![0..2, 2..4, 4..7]);
    }

    mod properties {
        use super::*;
        use proptest::prelude::*;

        proptest! {
            #![proptest_config(ProptestConfig { cases: 256, rng_seed: proptest::test_runner::RngSeed::Fixed(12), ..ProptestConfig::default() })]
            /// Round trip over the physiological box: a VPP mapped forward
            /// to FMCH (eq. 16, 13, 11), sampled noise-free, is estimated
            /// back exactly (eq. 12, 18, 19), whatever the number of
            /// samples, the psi range, the leg force profile and the order.
            #[test]
            fn noise_free_round_trip(
                r_vpp in 0.02f64..0.6, gamma in -0.3f64..0.3, r_h in 0.0f64..0.2, l in 0.8f64..1.05,
                n in 3usize..200, lo in -0.5f64..-0.05, width in 0.05f64..0.8, f0 in 100.0f64..1500.0,
                shift in 0usize..200,
            ) {
                let (c, psi0) = fmch_for_vpp(r_vpp, gamma, r_h, l);
                let mut s: Vec<Sample> = (0..n).map(|i| {
                    let psi = lo + width * i as f64 / (n - 1) as f64;
                    let force = f0 * (1.0 + 0.3 * (7.0 * psi).sin());
                    Sample { t: i as f64, psi, tau: c * force * (psi - psi0), force, length: l }
                }).collect();
                s.rotate_left(shift % n);
                let e = estimate_vpp(&s, &VppOptions { r_h, force_floor: ForceFloor::Absolute(0.0) }).unwrap();
                prop_assert_eq!(e.status, FitStatus::Ok);
                prop_assert!((e.c.unwrap().value - c).abs() < 1e-11);
                prop_assert!((e.psi0.unwrap().value - psi0).abs() < 1e-9);
                prop_assert!((e.r_vpp.unwrap().value - r_vpp).abs() < 1e-9 * (1.0 + r_vpp));
                prop_assert!((e.gamma.unwrap().value - gamma).abs() < 1e-8, "{:?} vs {}", e.gamma, gamma);
            }

            /// With noise: r2 in [0, 1], standard errors finite and >= 0,
            /// and the fitted residuals sum to 0 and are orthogonal to psi
            /// (the normal equations, checked independently of the fit).
            #[test]
            fn noisy_fits_satisfy_the_normal_equations(
                seed in 0u64..10_000, n in 3usize..100, sigma in 0.0f64..0.05,
            ) {
                let mut rng = Rng(seed);
                let x: Vec<f64> = (0..n).map(|_| rng.uniform() - 0.5).collect();
                let y: Vec<f64> = x.iter().map(|x| 0.01 + 0.3 * x + sigma * rng.normal()).collect();
                let f = fit_line(&x, &y).unwrap();
                prop_assert!((0.0..=1.0).contains(&f.r2));
                prop_assert!(f.slope_se >= 0.0 && f.slope_se.is_finite());
                prop_assert!(f.intercept_se >= 0.0 && f.intercept_se.is_finite());
                let e: Vec<f64> = x.iter().zip(&y).map(|(x, y)| y - f.intercept - f.slope * x).collect();
                let scale = y.iter().map(|v| v.abs()).sum::<f64>() + 1.0;
                prop_assert!(e.iter().sum::<f64>().abs() < 1e-12 * scale);
                prop_assert!(e.iter().zip(&x).map(|(e, x)| e * x).sum::<f64>().abs() < 1e-12 * scale);
            }
        }
    }
}
