//! The Jacobian `DP` of the step map from the variational equations with
//! saltation matrices, in one augmented integration.
//!
//! The extended state is `Q = (q, x_B)`: the six CoM/trunk states and the
//! foot of leg B, which is constant in time but set at touchdown from the
//! state there. Along each phase the sensitivity `Phi = dQ/dz` (7 x 5)
//! obeys `Phi' = DF(Q) Phi`, evaluated exactly with forward-mode dual
//! numbers (one dual evaluation of the vector field gives `DF Phi`). At an
//! event with guard `g(Q) = 0`, reset `Q+ = R(Q-)` and fields `F-`, `F+`,
//! the sensitivity jumps by the saltation matrix
//!
//! ```text
//! Phi+ = DR Phi- + (F+ - DR F-) (Dg Phi-) / (Dg F-)
//! ```
//!
//! (Aizerman & Gantmacher 1958; e.g. Leine & Nijmeijer, *Dynamics and
//! Bifurcations of Non-Smooth Mechanical Systems*, 2004, Sec. 7.4). At
//! touchdown `R` sets `x_B = x_h + sqrt(l0^2 - y_h^2)`; at takeoff `R` is the
//! identity; at the final section only the time correction
//! `Phi - F (Dh Phi) / (Dh F)` applies. Finally `z' = (y - r_h sin phi, x',
//! y', phi, phi')` is differentiated.
//!
//! Every saltation divides by `Dg F`, the guard's rate along the flow. At a
//! grazing event it vanishes and `DP` is unbounded (the event time depends
//! on the square root of a perturbation). When `|Dg F| <= GRAZING_COS |Dg|
//! |F|` (Euclidean norms over the six states) the Jacobian is refused with
//! [`FailureReason::Grazing`] instead of returning huge or Inf/NaN entries;
//! a non-finite `Dg F` or Jacobian is [`FailureReason::NonFinite`].

use fmch_model::walk::{HybridFlow, body, drive};
use fmch_model::{
    Body, Dual, FailureReason, Model, Phase, PhaseProblem, Problem, Scalar, SectionState, StepFailure,
    integrator::Direction,
};

use crate::linalg::Mat5;
use crate::map::StepMap;
use nalgebra::{SMatrix, SVector};

/// The smallest `|Dg F| / (|Dg| |F|)` (the cosine between the guard's
/// gradient and the flow, norms over the six states) at which a saltation
/// matrix is applied; below it the Jacobian is [`FailureReason::Grazing`].
///
/// Why 1e-6: the saltation term scales as `1 / cos`, and the event state is
/// only known to the integration tolerance, so `Dg F` carries an absolute
/// error of about `rtol |Dg| |F|`: a relative error of `rtol / cos` in the
/// saltation term. At `cos = 1e-6` that is 1e-2 at the default rtol 1e-8 and
/// 1e-4 at the 1e-10 used for fixed points; a smaller cosine would let the
/// rounding, not the map, decide the multipliers. The linearisation is also
/// only valid within a distance of order `cos^2` of `z` near grazing, so a
/// Jacobian this close to grazing says little about finite perturbations
/// anyway. The Table II gait's events have cosines of order 0.01 to 1, far
/// above it.
pub const GRAZING_COS: f64 = 1e-6;

const NQ: usize = 7;
/// The augmented state's length for `nz` sensitivity columns.
const fn augmented(nz: usize) -> usize {
    NQ + NQ * nz
}

/// One phase of the augmented flow with `NZ` sensitivity columns (`NA =
/// 7 + 7 NZ` states).
struct VarProblem<'a, const NZ: usize, const NA: usize> {
    phase: PhaseProblem<'a>,
}

#[inline]
fn phi_row<const NZ: usize, const NA: usize>(y: &[f64; NA], i: usize) -> [f64; NZ] {
    // Element by element: a fixed-size copy the compiler keeps in
    // registers (a slice copy is a call to memcpy, twelve per evaluation).
    let mut r = [0.0; NZ];
    for (j, rj) in r.iter_mut().enumerate() {
        *rj = y[phi_index::<NZ>(i, j)];
    }
    r
}

/// The state `(q, x_B)` of the augmented state as dual numbers, each with
/// its sensitivity row.
#[inline(always)]
fn duals<const NZ: usize, const NA: usize>(y: &[f64; NA]) -> (Body<Dual<NZ>>, Dual<NZ>) {
    let mut q = [Dual::<NZ>::cst(0.0); 6];
    for (i, qi) in q.iter_mut().enumerate() {
        *qi = Dual::new(y[i], phi_row(y, i));
    }
    (Body::from(q), Dual::new(y[6], phi_row(y, 6)))
}

/// Writes the field `f` on dual numbers as `(q', 0, DF Phi)`: every
/// component, so the integrator's stages need neither zeroing nor a copy.
#[inline(always)]
fn store_field<const NZ: usize, const NA: usize>(f: &[Dual<NZ>; 6], dy: &mut [f64; NA]) {
    for i in 0..6 {
        dy[i] = f[i].v;
        for j in 0..NZ {
            dy[phi_index::<NZ>(i, j)] = f[i].d[j];
        }
    }
    // The foot of leg B and its sensitivity row are constant in time.
    dy[6] = 0.0;
    for j in 0..NZ {
        dy[phi_index::<NZ>(6, j)] = 0.0;
    }
}

impl<const NZ: usize, const NA: usize> Problem<NA, 5> for VarProblem<'_, NZ, NA> {
    fn rhs(&self, t: f64, y: &[f64; NA]) -> [f64; NA] {
        let mut dy = [0.0; NA];
        self.rhs_into(t, y, &mut dy);
        dy
    }
    /// `(q', 0, DF Phi)`.
    #[inline]
    fn rhs_into(&self, _t: f64, y: &[f64; NA], dy: &mut [f64; NA]) {
        let (q, foot_b) = duals::<NZ, NA>(y);
        store_field(&self.phase.rhs_generic(&q, foot_b), dy);
    }
    fn events(&self, t: f64, y: &[f64; NA]) -> [f64; 5] {
        let q: [f64; 6] = y[..6].try_into().expect("6 states");
        self.phase.events(t, &q)
    }
    /// The field and the events from the legs it computes (the FSAL stage),
    /// as the plain map's phases do: the event values are the plain
    /// [`Problem::rhs_and_events`]'s bits at the same state.
    #[inline]
    fn rhs_and_events_into(&self, _t: f64, y: &[f64; NA], dy: &mut [f64; NA]) -> [f64; 5] {
        let (q, foot_b) = duals::<NZ, NA>(y);
        let (f, g) = self.phase.rhs_and_events_generic(&q, foot_b);
        store_field(&f, dy);
        g
    }
    fn event(&self, k: usize, t: f64, y: &[f64; NA]) -> f64 {
        let q: [f64; 6] = y[..6].try_into().expect("6 states");
        self.phase.event(k, t, &q)
    }
    fn directions(&self) -> [Direction; 5] {
        self.phase.directions()
    }
    fn error_dims(&self) -> usize {
        6
    }
    fn event_dims(&self) -> usize {
        6
    }
    /// The sensitivity row of `x_B`, stored last, is constant in a phase.
    fn varying_dims(&self) -> usize {
        NA - NZ
    }
}

/// The sensitivity block `Phi = dQ/dz` (7 x NZ: the columns of the
/// requested section coordinates) is stored row by row after `Q`, so that
/// row `i`, the sensitivity of `Q_i`, is contiguous for the dual numbers of
/// the vector field. The saltation updates below work on that storage in
/// place, with plain loops: the nalgebra products they were written with
/// stayed calls in builds with less inlining (CI's flags), about 3% of a
/// Jacobian there, and they sum in the same order (the first term, then
/// the next added to it), so the bits are the same.
#[inline(always)]
fn phi_index<const NZ: usize>(i: usize, k: usize) -> usize {
    NQ + NZ * i + k
}

/// `w^T Phi` (1 x NZ) for a gradient `w` over `Q`, summed over the rows in
/// order.
fn row_times_phi<const NZ: usize, const NA: usize>(w: &[f64; NQ], y: &[f64; NA]) -> [f64; NZ] {
    let mut r = [0.0; NZ];
    for (k, rk) in r.iter_mut().enumerate() {
        let mut acc = w[0] * y[phi_index::<NZ>(0, k)];
        for (i, wi) in w.iter().enumerate().skip(1) {
            acc += wi * y[phi_index::<NZ>(i, k)];
        }
        *rk = acc;
    }
    r
}

/// Gradient of a scalar function of `(q, x_B)` by dual numbers.
fn gradient<F: Fn(&Body<Dual<NQ>>, Dual<NQ>) -> Dual<NQ>>(q: &Body<f64>, foot_b: f64, f: F) -> [f64; NQ] {
    let q = <[f64; 6]>::from(*q);
    let mut qd = [Dual::<NQ>::cst(0.0); 6];
    for (i, qi) in qd.iter_mut().enumerate() {
        *qi = Dual::var(q[i], i);
    }
    f(&Body::from(qd), Dual::var(foot_b, 6)).d
}

/// `a . b` over the six states (the first six entries of the gradient
/// `a` over `Q`), summed in order from zero (as nalgebra's `dot` sums a
/// vector of this length, so the bits are its bits).
fn dot6(a: &[f64; NQ], b: &[f64; 6]) -> f64 {
    let mut acc = 0.0;
    for i in 0..6 {
        acc += a[i] * b[i];
    }
    acc
}

/// The saltation denominator `Dg F` of a guard gradient `dg` (over the six
/// states) and a field `f`, or why it cannot be divided by: non-finite, or
/// grazing (`|Dg F| <= GRAZING_COS |Dg| |F|`, which includes `Dg F = 0`).
pub fn saltation_denominator(dg: &[f64; 6], f: &[f64; 6]) -> Result<f64, FailureReason> {
    let (dg, f) = (SVector::from(*dg), SVector::from(*f));
    let d = dg.dot(&f);
    let scale = dg.norm() * f.norm();
    if !(d.is_finite() && scale.is_finite()) {
        return Err(FailureReason::NonFinite);
    }
    if d.abs() <= GRAZING_COS * scale {
        return Err(FailureReason::Grazing);
    }
    Ok(d)
}

/// The step's flow with its sensitivities: the state `(q, x_B, Phi)` and
/// the saltation matrices at touchdown, takeoff and the section, for
/// [`fmch_model::walk::drive`].
struct Variational<'m, const NZ: usize> {
    model: &'m Model,
    /// The section coordinates (indices into `z`) of the columns.
    cols: [usize; NZ],
}

impl<const NZ: usize, const NA: usize> HybridFlow<NA> for Variational<'_, NZ> {
    type Phase<'a> = VarProblem<'a, NZ, NA>;
    fn problem<'a>(phase: PhaseProblem<'a>) -> VarProblem<'a, NZ, NA> {
        VarProblem { phase }
    }
    fn observes(&self) -> bool {
        false
    }
    /// `(q0, 0, dQ0/dz)`: `x = r_h cos phi`, `y = y_h + r_h sin phi`, the
    /// rest identity; `x_B` (and its row) is set at touchdown.
    fn initial(&mut self, q0: &Body<f64>) -> [f64; NA] {
        let r_h = self.model.r_h;
        let mut y = [0.0; NA];
        y[..6].copy_from_slice(&<[f64; 6]>::from(*q0));
        let (s, c) = q0.phi.sin_cos();
        #[rustfmt::skip]
        let all = SMatrix::<f64, NQ, 5>::from_row_slice(&[
            0.0, 0.0, 0.0, -r_h * s, 0.0,
            1.0, 0.0, 0.0, r_h * c, 0.0,
            0.0, 0.0, 0.0, 1.0, 0.0,
            0.0, 1.0, 0.0, 0.0, 0.0,
            0.0, 0.0, 1.0, 0.0, 0.0,
            0.0, 0.0, 0.0, 0.0, 1.0,
            0.0, 0.0, 0.0, 0.0, 0.0,
        ]);
        for i in 0..NQ {
            for (k, &c) in self.cols.iter().enumerate() {
                y[phi_index::<NZ>(i, k)] = all[(i, c)];
            }
        }
        y
    }
    /// The saltation update `Phi+ = DR Phi- + (F+ - DR F-) (Dg Phi-) / (Dg
    /// F-)` (module docs) at the event that ends `before`.
    fn reset(
        &mut self,
        before: &PhaseProblem<'_>,
        after: Option<&PhaseProblem<'_>>,
        y: &mut [f64; NA],
    ) -> Result<(), FailureReason> {
        let qv = body(y);
        let fb = y[6];
        let f_minus = before.rhs_generic(&qv, fb);
        let g = gradient(&qv, fb, |q, b| before.primary_guard(q, b));
        let dg_f = saltation_denominator(&g[..6].try_into().expect("6 states"), &f_minus)?;
        let dg_phi = row_times_phi::<NZ, NA>(&g, y);
        // The jump of the field across the event (F+ - F- on q; at the
        // section, where the flow stops, -F-).
        let f_plus = match (before.phase, after) {
            (Phase::SingleSupportA, Some(next)) => {
                // The driver has placed the foot: x_B = touchdown_foot(q),
                // whose row is Dfoot Phi - (Dfoot F-) (Dg Phi) / (Dg F-).
                let foot = next.foot_b;
                let dfoot = gradient(&qv, 0.0, |q, _| self.model.touchdown_foot(q));
                let c = dot6(&dfoot, &f_minus) / dg_f;
                let row = row_times_phi::<NZ, NA>(&dfoot, y);
                for k in 0..NZ {
                    y[phi_index::<NZ>(6, k)] = row[k] - dg_phi[k] * c;
                }
                y[6] = foot;
                Some(next.rhs_generic(&qv, foot))
            }
            (_, Some(next)) => Some(next.rhs_generic(&qv, fb)),
            (_, None) => None,
        };
        let jump: [f64; 6] = match f_plus {
            Some(f) => std::array::from_fn(|i| f[i] - f_minus[i]),
            None => f_minus.map(|f| -f),
        };
        for (i, ji) in jump.iter().enumerate() {
            for (k, dk) in dg_phi.iter().enumerate() {
                y[phi_index::<NZ>(i, k)] += ji * dk / dg_f;
            }
        }
        Ok(())
    }
}

impl StepMap {
    /// `P(z)` and `DP(z)` from one integration of the variational equations
    /// with saltation matrices at touchdown, takeoff and the section, driven
    /// through the same phase sequence as the plain step
    /// ([`fmch_model::walk::drive`]). The first trial step comes from the
    /// initial-step rule at `z`, as in the plain map: the result depends on
    /// `z` alone.
    pub fn jacobian_variational(&mut self, z: &[f64; 5]) -> Result<([f64; 5], Mat5), StepFailure> {
        self.sensitivities::<5, { augmented(5) }>(z, [0, 1, 2, 3, 4])
    }

    /// `P(z)` and the columns `cols` of `DP(z)` (5 x NZ, column `k` is
    /// `dP/dz_{cols[k]}`), from the integration of
    /// [`StepMap::jacobian_variational`] with only those sensitivities
    /// (`NA = 7 + 7 NZ` states): forward-mode derivatives are computed
    /// column by column, so each column is the full Jacobian's bit for bit
    /// (test `the_family_columns_are_those_of_the_full_jacobian`), at
    /// `NZ / 5` of the derivative work. Newton in the family formulation
    /// needs only the four columns of its unknowns.
    pub fn sensitivities<const NZ: usize, const NA: usize>(
        &mut self,
        z: &[f64; 5],
        cols: [usize; NZ],
    ) -> Result<([f64; 5], SMatrix<f64, 5, NZ>), StepFailure> {
        const { assert!(NA == augmented(NZ), "NA must be 7 + 7 NZ") };
        self.variational_evaluations += 1;
        let model = self.model;
        let opts = self.opts;
        let q0 = SectionState::from_array(*z).to_q(model.r_h, 0.0);
        let mut flow = Variational::<NZ> { model: &model, cols };
        let d = drive::<NA, _>(&mut flow, &model, &opts, &q0, 0.0, None, &mut self.stats)?;
        let y = d.ms.y;
        let q_end = body(&y);
        let next = SectionState::from_q(&q_end, model.r_h).to_array();
        let (_, c_end) = q_end.phi.sin_cos();
        // z = (y - r_h sin phi, x', y', phi, phi') of Q.
        let r_c = model.r_h * c_end;
        let dp = SMatrix::<f64, 5, NZ>::from_fn(|r, k| match r {
            0 => y[phi_index::<NZ>(1, k)] - y[phi_index::<NZ>(2, k)] * r_c,
            _ => y[phi_index::<NZ>([3, 4, 2, 5][r - 1], k)],
        });
        if !dp.iter().chain(&next).all(|v| v.is_finite()) {
            return Err(StepFailure {
                reason: FailureReason::NonFinite,
                phase: Phase::SingleSupportB,
                t: d.ms.t,
                q: q_end,
                integrator_error: None,
            });
        }
        Ok((next, dp))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fmch_model::{Params, SimOptions};

    /// The plain step and the variational Jacobian run through the same
    /// driver, so they must agree on where a step fails: same reason, same
    /// phase, and the same time (both integrate the six body states with the
    /// same error norm; the duals' value parts are the plain field).
    /// Expected values are the plain step's, computed independently of the
    /// dual-number field.
    #[test]
    fn the_variational_step_fails_where_the_plain_step_fails() {
        let params = Params::default();
        let opts = SimOptions::with_rtol(1e-8);
        let z0 = SectionState::default().to_array();
        let (mut failures, mut steps) = (std::collections::BTreeSet::new(), 0);
        for i in 0..9 {
            for j in 0..9 {
                let mut z = z0;
                // Speeds from 0.2 to 2.6 m/s, vertical velocities from
                // -0.8 to 0.8 m/s: stalls, flights and steps.
                z[1] = 0.2 + 0.3 * i as f64;
                z[2] = -0.8 + 0.2 * j as f64;
                let plain = StepMap::new(&params, &opts).unwrap().step(&SectionState::from_array(z));
                let var = StepMap::new(&params, &opts).unwrap().jacobian_variational(&z);
                match (plain, var) {
                    (Ok(s), Ok((next, _))) => {
                        steps += 1;
                        for (a, b) in s.next.to_array().iter().zip(&next) {
                            assert!((a - b).abs() < 1e-12, "{z:?}: {a} vs {b}");
                        }
                    }
                    (Err(a), Err(b)) => {
                        assert_eq!((a.reason, a.phase), (b.reason, b.phase), "{z:?}");
                        assert!((a.t - b.t).abs() < 1e-9, "{z:?}: t {} vs {}", a.t, b.t);
                        failures.insert(a.reason.name());
                    }
                    (a, b) => panic!("{z:?}: plain {a:?}, variational {b:?}"),
                }
            }
        }
        // The grid must exercise both outcomes and several failure kinds.
        assert!(steps >= 3 && failures.len() >= 2, "{steps} steps, failures {failures:?}");
    }

    /// The augmented integration's `P(z)` is the plain map's to rounding:
    /// the dual field sums the accelerations in another order than the f64
    /// field (`Scalar::SHORT_CHAIN`), and the step-size control carries
    /// those ulps along (measured: at most 4.7e-13 relative over these
    /// states). Expected values: the plain map at the same state, from a
    /// separate `StepMap` (f64 arithmetic, no dual numbers).
    #[test]
    fn a_variational_trial_is_the_plain_map() {
        let mut steps = 0;
        for (k_n, mu, c) in [(10.0, 0.2, 0.1), (20.0, 0.3, 0.26), (40.0, 0.4, 0.5)] {
            let params = Params { k_n, mu, c, ..Params::default() };
            for rtol in [1e-6, 1e-8, 1e-10] {
                let opts = SimOptions::with_rtol(rtol);
                let mut plain = StepMap::new(&params, &opts).unwrap();
                let mut var = StepMap::new(&params, &opts).unwrap();
                // The sweep's seed grid (hip height 0.9-0.99 l0, trunk rate
                // +-1 rad/s) at three speeds.
                for i in 0..4 {
                    for j in 0..5 {
                        for v in [0.5, 0.9, 1.3] {
                            let z = [0.9 + 0.03 * i as f64, v, 0.0, std::f64::consts::FRAC_PI_2, -1.0 + 0.5 * j as f64];
                            match (plain.eval(&z), var.jacobian_variational(&z)) {
                                (Ok(a), Ok((b, _))) => {
                                    steps += 1;
                                    for (x, y) in a.iter().zip(&b) {
                                        let rel = (x - y).abs() / x.abs().max(1.0);
                                        assert!(rel < 1e-11, "{z:?} at {rtol}: {x} vs {y}");
                                    }
                                }
                                (Err(a), Err(b)) => assert_eq!(a.reason, b.reason, "{z:?} at {rtol}"),
                                (a, b) => panic!("{z:?} at {rtol}: plain {a:?}, variational {b:?}"),
                            }
                        }
                    }
                }
            }
        }
        assert!(steps >= 50, "only {steps} states took a step");
    }

    /// Expected values: the full five-column Jacobian of the same state
    /// and options (one more derivative direction in the same integration).
    #[test]
    fn the_family_columns_are_those_of_the_full_jacobian() {
        let params = Params::default();
        let mut compared = 0;
        for rtol in [1e-6, 1e-10] {
            let opts = SimOptions::with_rtol(rtol);
            let mut map = StepMap::new(&params, &opts).unwrap();
            for (dy, dphi) in [(0.0, 0.0), (-0.003, 0.1), (0.0, -0.2)] {
                let z = [0.99 + dy, 1.0, 0.01, std::f64::consts::FRAC_PI_2, dphi];
                let full = map.jacobian_variational(&z);
                let four = map.sensitivities::<4, { augmented(4) }>(&z, [0, 2, 3, 4]);
                match (full, four) {
                    (Ok((p5, j5)), Ok((p4, j4))) => {
                        compared += 1;
                        assert_eq!(p5.map(f64::to_bits), p4.map(f64::to_bits));
                        for (k, c) in [0, 2, 3, 4].into_iter().enumerate() {
                            for i in 0..5 {
                                assert_eq!(j5[(i, c)].to_bits(), j4[(i, k)].to_bits(), "{z:?} ({i}, {c}) at {rtol}");
                            }
                        }
                    }
                    (Err(a), Err(b)) => assert_eq!(a.reason, b.reason),
                    (a, b) => panic!("{z:?}: five columns {a:?}, four {b:?}"),
                }
            }
        }
        assert!(compared >= 3, "only {compared} states took a step");
    }

    #[test]
    fn grazing_and_non_finite_saltations_are_refused() {
        let dg = [0.0, 1.0, 0.0, 0.0, 0.0, 0.0];
        // Transversal: Dg F = 0.5.
        assert_eq!(saltation_denominator(&dg, &[1.0, 0.5, 0.0, 0.0, -9.8, 0.0]), Ok(0.5));
        // Tangent to the guard surface: exactly and nearly (cos = 1e-7).
        assert_eq!(saltation_denominator(&dg, &[1.0, 0.0, 0.0, 0.0, -9.8, 0.0]), Err(FailureReason::Grazing));
        let f = [1.0, 1e-7, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(saltation_denominator(&dg, &f), Err(FailureReason::Grazing));
        // Just above the threshold.
        let f = [1.0, 2e-6, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(saltation_denominator(&dg, &f), Ok(2e-6));
        // A zero gradient or field is grazing too; NaN is non-finite.
        assert_eq!(saltation_denominator(&[0.0; 6], &f), Err(FailureReason::Grazing));
        let nan = [f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(saltation_denominator(&dg, &nan), Err(FailureReason::NonFinite));
    }

    /// The variational flow's FSAL stage takes its event values from the
    /// dual field's legs (`rhs_and_events_into`); they must be the plain
    /// phase's fused event values bit for bit, and its field the stages'
    /// field (`rhs_into`) bit for bit, at any state of any phase, for every
    /// controller. The expected values come from the `f64` code, which
    /// computes them without dual numbers. Both go through
    /// `PhaseProblem::rhs_and_events_generic`; a fault in it that both
    /// share is for `fmch-model`'s `the_three_event_codings_and_the_field_agree`
    /// to find, which holds it to the separately coded `events`.
    #[test]
    fn the_fused_events_are_the_plain_phases_bits() {
        use fmch_model::{HipKind, Limits, Model};
        const NA: usize = augmented(5);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let limits = Limits::default();
        let mut fast_ds = 0;
        for hip in HipKind::ALL {
            let params = Params { hip, k_hip: 150.0, ..Params::default() };
            let model = Model::new(&params);
            for phase in [Phase::SingleSupportA, Phase::DoubleSupport, Phase::SingleSupportB] {
                let p = PhaseProblem { model: &model, limits: &limits, phase, foot_a: 0.0, foot_b: 0.55 };
                let var = VarProblem::<5, NA> { phase: p };
                // A grid of hip positions, from behind foot A to beyond
                // foot B (both legs within the hip angle's fast range for
                // some, outside for others), and of trunk angles and hip
                // heights around the paper's mid-stance state.
                for k in 0..40 {
                    let (i, j) = ((k % 8) as f64, (k / 8) as f64);
                    let z0 = SectionState::default();
                    let z = SectionState {
                        y_h: z0.y_h - 0.015 * j,
                        vy: 0.1 * (j - 2.0),
                        phi: z0.phi + 0.06 * (j - 2.0),
                        dphi: 0.1 * (i - 3.5),
                        ..z0
                    };
                    let s = k as f64 / 39.0;
                    let q: [f64; 6] = z.to_q(params.r_h, -0.2 + 0.9 * i / 7.0).into();
                    let mut y = [0.0; NA];
                    y[..6].copy_from_slice(&q);
                    y[6] = p.foot_b;
                    for (j, v) in y[NQ..].iter_mut().enumerate() {
                        *v = (0.37 * j as f64 + s).sin();
                    }
                    let (mut f_fused, mut f_stage) = ([0.0; NA], [0.0; NA]);
                    let g = var.rhs_and_events_into(0.0, &y, &mut f_fused);
                    var.rhs_into(0.0, &y, &mut f_stage);
                    let (_, g_plain) = p.rhs_and_events(0.0, &q);
                    assert_eq!(bits(&g), bits(&g_plain), "{hip:?} {phase:?} {q:?}");
                    assert_eq!(bits(&f_fused), bits(&f_stage), "{hip:?} {phase:?} {q:?}");
                    let hip_y = q[1] - params.r_h * q[2].sin();
                    let fast = |foot: f64| {
                        let x = q[0] - params.r_h * q[2].cos() - foot;
                        hip_y > 0.0 && x.abs() <= 0.45 * hip_y
                    };
                    if phase == Phase::DoubleSupport && fast(p.foot_a) && fast(p.foot_b) {
                        fast_ds += 1;
                    }
                }
            }
        }
        // Some double-support states take the two-lane fields (legs near
        // vertical), so that both of their codings are compared.
        assert!(fast_ds > 10, "{fast_ds} double-support states in the two-lane range");
    }
}
