//! The equations of motion of the BTSLIP model (eq. 1–5 with the
//! corrections of `docs/model.md`), written once for any [`Scalar`] so that
//! the same code gives values and exact derivatives.
//!
//! The configuration state is a [`Body`]: CoM position (m), trunk angle
//! from the horizontal (rad, counter-clockwise, upright is `pi/2`) and their
//! rates. Feet are points `(x_i, 0)` on the ground. Plane geometry (hip
//! position and velocity, leg vector, ground reaction force) is
//! `nalgebra::Vector2<S>`.

use crate::params::{HipController, LegPlacement, Params};
use crate::scalar::{Dual, DualX2, F64x2, Scalar};
use nalgebra::Vector2;
use std::f64::consts::PI;

/// The body state `q = (x, y, phi, x', y', phi')`: the trunk's centre of
/// mass and pitch, and their rates (`docs/model.md`, "State").
///
/// `#[repr(C)]` with six fields of one type, in the order of the
/// integrator's state vector `[S; 6]` (and of the first six components of
/// the variational state): [`From`] converts both ways at the integrator
/// boundary, a no-op after inlining.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body<S> {
    /// CoM horizontal position `x`, m.
    pub x: S,
    /// CoM height `y`, m.
    pub y: S,
    /// Trunk angle from the horizontal `phi`, rad, counter-clockwise;
    /// upright is `pi/2`.
    pub phi: S,
    /// CoM horizontal velocity `x'`, m/s.
    pub vx: S,
    /// CoM vertical velocity `y'`, m/s.
    pub vy: S,
    /// Trunk angular velocity `phi'`, rad/s.
    pub dphi: S,
}

impl<S> From<[S; 6]> for Body<S> {
    /// From `[x, y, phi, x', y', phi']`.
    #[inline(always)]
    fn from([x, y, phi, vx, vy, dphi]: [S; 6]) -> Self {
        Self { x, y, phi, vx, vy, dphi }
    }
}

impl<S> From<Body<S>> for [S; 6] {
    /// To `[x, y, phi, x', y', phi']`.
    #[inline(always)]
    fn from(q: Body<S>) -> Self {
        [q.x, q.y, q.phi, q.vx, q.vy, q.dphi]
    }
}

impl<S: Scalar> Body<S> {
    /// CoM velocity `(x', y')`, m/s.
    #[inline]
    pub fn velocity(&self) -> Vector2<S> {
        Vector2::new(self.vx, self.vy)
    }

    /// The values, without derivative parts.
    #[inline(always)]
    pub fn re(&self) -> Body<f64> {
        Body {
            x: self.x.re(),
            y: self.y.re(),
            phi: self.phi.re(),
            vx: self.vx.re(),
            vy: self.vy.re(),
            dphi: self.dphi.re(),
        }
    }
}

impl Body<f64> {
    /// Whether every component is finite.
    #[inline]
    pub fn is_finite(&self) -> bool {
        <[f64; 6]>::from(*self).iter().all(|v| v.is_finite())
    }
}

/// The parameters the vector field needs, resolved once per step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Model {
    /// Mass, kg.
    pub m: f64,
    /// Pitch inertia, kg m^2.
    pub j: f64,
    /// Hip below CoM, m.
    pub r_h: f64,
    /// Leg rest length, m.
    pub l0: f64,
    /// Gravity, m/s^2.
    pub g: f64,
    /// Leg stiffness `K = k_N m g / l0`, N/m.
    pub k: f64,
    /// Hip controller.
    pub hip: HipController,
    /// Leg placement.
    pub leg: LegPlacement,
    /// `1 / m`, 1/kg.
    pub inv_m: f64,
    /// `1 / J`, 1/(kg m^2).
    pub inv_j: f64,
}

impl Model {
    /// Resolves the parameters (assumed validated).
    pub fn new(p: &Params) -> Self {
        Self {
            m: p.m,
            j: p.j,
            r_h: p.r_h,
            l0: p.l0,
            g: p.g,
            k: p.leg_stiffness(),
            hip: p.hip_controller(),
            leg: p.leg_placement(),
            inv_m: 1.0 / p.m,
            inv_j: 1.0 / p.j,
        }
    }

    /// Hip position (eq. 1), m: `x_h = x - r_h cos phi`, `y_h = y - r_h sin
    /// phi`.
    #[inline]
    pub fn hip<S: Scalar>(&self, q: &Body<S>) -> Vector2<S> {
        let (s, c) = q.phi.sin_cos();
        self.hip_at(q, s, c)
    }

    /// [`Model::hip`] with `(sin phi, cos phi)` already known.
    #[inline(always)]
    fn hip_at<S: Scalar>(&self, q: &Body<S>, s: S, c: S) -> Vector2<S> {
        Vector2::new(q.x - c.scale(self.r_h), q.y - s.scale(self.r_h))
    }

    /// Hip velocity, m/s: `x_h' = x' + r_h phi' sin phi`, `y_h' = y' - r_h
    /// phi' cos phi`.
    #[inline]
    pub fn hip_velocity<S: Scalar>(&self, q: &Body<S>) -> Vector2<S> {
        let (s, c) = q.phi.sin_cos();
        self.hip_velocity_at(q, s, c)
    }

    /// [`Model::hip_velocity`] with `(sin phi, cos phi)` already known.
    #[inline(always)]
    fn hip_velocity_at<S: Scalar>(&self, q: &Body<S>, s: S, c: S) -> Vector2<S> {
        let w = q.dphi;
        Vector2::new(q.vx + (s * w).scale(self.r_h), q.vy - (c * w).scale(self.r_h))
    }

    /// Everything about leg `i` with its foot at `(foot, 0)` (eq. 2, 5, 7–12).
    #[inline]
    pub fn leg<S: Scalar>(&self, q: &Body<S>, foot: S) -> Leg<S> {
        self.leg_at(self.hip(q), q.phi, foot)
    }

    /// [`Model::leg`] with the hip position already known.
    #[inline(always)]
    fn leg_at<S: Scalar>(&self, hip: Vector2<S>, phi: S, foot: S) -> Leg<S> {
        self.leg_terms(leg_vector(hip, foot), phi).leg
    }

    /// The leg with the leg vector `d` (foot to hip) and the terms of the
    /// vector field that do not wait for its hip torque (see
    /// [`Model::field`]).
    #[inline(always)]
    fn leg_terms<S: Scalar>(&self, d: Vector2<S>, phi: S) -> LegTerms<S> {
        let l2 = d.x * d.x + d.y * d.y;
        // 1 / l^2 by its own division, which runs beside the square root
        // instead of after it; 1 / l = l (1 / l^2).
        let inv_l2 = S::cst(1.0) / l2;
        let l = l2.sqrt_with_inv(inv_l2);
        let inv_l = l * inv_l2;
        let f = (S::cst(self.l0) - l).scale(self.k);
        let psi = d.y.hip_angle(d.x, phi, inv_l2);
        let tau = self.hip.torque(f, l, psi);
        // The GRF (eq. 5) is the spring force along the leg, a d with a =
        // F / l, plus the force of the hip torque across it, b (d_y, -d_x)
        // with b = tau / l^2.
        let a = f * inv_l;
        let b = tau * inv_l2;
        let grf = Vector2::new(a * d.x + b * d.y, a * d.y - b * d.x);
        LegTerms { leg: Leg { l, f, theta: psi + phi, psi, tau, grf }, d, a, inv_l2 }
    }

    /// The vector field `q' = f(q)` with the legs whose feet are given in
    /// contact (eq. 3–4 with the corrections of docs/model.md), as the
    /// integrator's array `[x', y', phi', x'', y'', phi'']`:
    ///
    /// ```text
    /// m x''   = sum GRF_x,i
    /// m y''   = sum GRF_y,i - m g
    /// J phi'' = sum tau_i + r_h sum (GRF_x,i sin phi - GRF_y,i cos phi)
    /// ```
    #[inline]
    pub fn rhs<S: Scalar>(&self, q: &Body<S>, feet: &[S]) -> [S; 6] {
        self.field(q, feet, S::SHORT_CHAIN, |_, _| {}).0
    }

    /// [`Model::rhs`], the legs it computed (up to two; unused entries are
    /// copies of the first) and the hip position, for event functions.
    #[inline(always)]
    pub fn rhs_with_legs<S: Scalar>(&self, q: &Body<S>, feet: &[S]) -> ([S; 6], [Leg<S>; 2], Vector2<S>) {
        let z = S::cst(0.0);
        let mut legs = [Leg { l: z, f: z, theta: z, psi: z, tau: z, grf: Vector2::new(z, z) }; 2];
        let (f, hip) = self.field(q, feet, S::SHORT_CHAIN, |k, leg| {
            if k < 2 {
                legs[k] = *leg;
            }
        });
        if feet.len() == 1 {
            legs[1] = legs[0];
        }
        (f, legs, hip)
    }

    /// The vector field, handing each leg to `on_leg`; always inlined so
    /// that the plain field keeps nothing of the legs.
    ///
    /// With `short_chain` (on `f64`, [`Scalar::SHORT_CHAIN`]) the sums of
    /// eq. 3–4 are regrouped so that each leg's hip torque, the last of its
    /// terms to be ready (it waits for the hip angle's polynomial), enters
    /// each acceleration through one multiplication and one addition. With
    /// the GRF `a d + b (d_y, -d_x)`, `a = F / l`, `b = tau / l^2`, and `(sin
    /// phi, cos phi) = (s, c)`:
    ///
    /// ```text
    /// m x''   = sum a d_x + tau (d_y / l^2)
    /// m y''   = sum a d_y - tau (d_x / l^2) - m g
    /// J phi'' = sum tau (1 + r_h (d_x c + d_y s) / l^2) + r_h a (d_x s - d_y c)
    /// ```
    ///
    /// (the last from `tau + r_h (GRF_x s - GRF_y c)`). The field is
    /// evaluated once per Runge–Kutta stage and each stage waits for the one
    /// before, so the length of this chain, not the number of operations,
    /// sets the cost of a step (Table II step 10.9 -> 10.0 us with the hip
    /// angle's own shortening). Without it (dual numbers) the GRFs are
    /// summed first, in fewer operations: the variational field has 5
    /// derivative parts per value and is throughput-bound (the regrouped
    /// form made a variational Jacobian 23 % more instructions and 4 %
    /// slower). The two agree to rounding (test).
    #[inline(always)]
    fn field<S: Scalar, F: FnMut(usize, &Leg<S>)>(
        &self,
        q: &Body<S>,
        feet: &[S],
        short_chain: bool,
        mut on_leg: F,
    ) -> ([S; 6], Vector2<S>) {
        let z = S::cst(0.0);
        let (s, c) = q.phi.sin_cos();
        let hip = self.hip_at(q, s, c);
        // Short chain: the accelerations, summed leg by leg.
        let (mut ddx, mut ddy, mut ddphi) = (z, -S::cst(self.g), z);
        // Few operations: the total GRF and hip torque.
        let (mut grf, mut tau) = (Vector2::new(z, z), z);
        for (k, &foot) in feet.iter().enumerate() {
            // The leg vector as (x - foot) - r_h cos phi: the foot's part
            // does not wait for the cosine.
            let d = Vector2::new((q.x - foot) - c.scale(self.r_h), hip.y);
            let LegTerms { leg, d, a, inv_l2 } = self.leg_terms(d, q.phi);
            if short_chain {
                let along = (d.x * c + d.y * s).scale(self.r_h);
                let across = (d.x * s - d.y * c).scale(self.r_h);
                let kx = (d.y * inv_l2).scale(self.inv_m);
                let ky = (d.x * inv_l2).scale(self.inv_m);
                let kphi = (S::cst(1.0) + along * inv_l2).scale(self.inv_j);
                // The torque-free part first, so that the torque is added
                // last.
                ddx = (ddx + (a * d.x).scale(self.inv_m)) + leg.tau * kx;
                ddy = (ddy + (a * d.y).scale(self.inv_m)) - leg.tau * ky;
                ddphi = (ddphi + (a * across).scale(self.inv_j)) + leg.tau * kphi;
            } else {
                grf += leg.grf;
                tau += leg.tau;
            }
            on_leg(k, &leg);
        }
        if !short_chain {
            ddx = grf.x.scale(self.inv_m);
            ddy = grf.y.scale(self.inv_m) - S::cst(self.g);
            ddphi = (tau + (grf.x * s - grf.y * c).scale(self.r_h)).scale(self.inv_j);
        }
        ([q.vx, q.vy, q.dphi, ddx, ddy, ddphi], hip)
    }

    /// [`Model::rhs`] in double support on values, feet `[A, B]`: the two
    /// legs side by side in the two lanes of a packed pair of `f64` (one
    /// packed division, square root, multiplication… for both on x86-64),
    /// which takes about a tenth off a Table II step. The same operations
    /// in the same order as [`Model::rhs`], so the same bits (test).
    /// On dual numbers (the variational equations) likewise, each lane a
    /// leg's dual numbers ([`Scalar::double_support_in_lanes`]).
    #[inline(always)]
    pub fn rhs_double_support<S: Scalar>(&self, q: &Body<S>, feet: [S; 2]) -> [S; 6] {
        match S::double_support_in_lanes(self, q, feet) {
            Some((field, _, _)) => field,
            None => self.rhs(q, &feet),
        }
    }

    /// [`Model::field`] on dual numbers (the few-operations grouping) for
    /// two legs in two lanes ([`DualX2`]), `None` where
    /// [`Model::double_support_lanes`] is: each lane one leg's
    /// [`Model::leg_terms`] and GRF, then the GRFs and torques summed leg A
    /// first, as the loop of [`Model::field`] does, so the same bits. With
    /// the values of the legs' unloading guards and of the hip height, as
    /// [`Model::double_support_lanes`] gives them (the same operations on
    /// the values, so the same bits).
    #[inline(always)]
    pub(crate) fn double_support_lanes_dual<const D: usize>(
        &self,
        q: &Body<Dual<D>>,
        feet: [Dual<D>; 2],
    ) -> Option<([Dual<D>; 6], [f64; 2], f64)> {
        let (s, c) = q.phi.sin_cos();
        let y = q.y - s.scale(self.r_h);
        let rc = c.scale(self.r_h);
        let (xa, xb) = ((q.x - feet[0]) - rc, (q.x - feet[1]) - rc);
        let w = crate::scalar::from_upright(q.phi.v);
        let (psi0, gain, times_force) = self.lanes_torque(y.v, [xa.v, xb.v], w)?;
        let v = |x: f64| DualX2::splat(Dual::cst(x));
        let (dx, dy, phi) = (DualX2::new(xa, xb), DualX2::splat(y), DualX2::splat(q.phi));
        let l2 = dx * dx + dy * dy;
        let inv_l2 = v(1.0) / l2;
        let l = l2.sqrt_with_inv(inv_l2);
        let inv_l = l * inv_l2;
        let f = (v(self.l0) - l).scale(self.k);
        // The hip angle's value as `hip_angle_near_vertical`'s fast path.
        let t = dx.v / dy.v;
        let psi = dy.hip_angle_with(dx, phi, inv_l2, crate::scalar::hip_angle_fast(t, w));
        let tau = if times_force { f.scale(gain) * (psi - v(psi0)) } else { (psi - v(psi0)).scale(gain) };
        let a = f * inv_l;
        let b = tau * inv_l2;
        let [gxa, gxb] = (a * dx + b * dy).to_array();
        let [gya, gyb] = (a * dy - b * dx).to_array();
        let [ta, tb] = tau.to_array();
        let [fa, fb] = f.to_array();
        let unloading = [unloading_guard(fa, gya).re(), unloading_guard(fb, gyb).re()];
        let z = Dual::cst(0.0);
        let (grf_x, grf_y, tau) = ((z + gxa) + gxb, (z + gya) + gyb, (z + ta) + tb);
        let ddx = grf_x.scale(self.inv_m);
        let ddy = grf_y.scale(self.inv_m) - Dual::cst(self.g);
        let ddphi = (tau + (grf_x * s - grf_y * c).scale(self.r_h)).scale(self.inv_j);
        Some(([q.vx, q.vy, q.dphi, ddx, ddy, ddphi], unloading, y.v))
    }

    /// [`Model::rhs_double_support`], each leg's unloading guard
    /// ([`Leg::unloading`]) and the hip height, m: what the double-support
    /// phase's events need with its field ([`Model::rhs_with_legs`], bit
    /// for bit).
    /// On dual numbers the field carries its derivative parts and the
    /// guards are the values (the variational flow's events).
    #[inline(always)]
    pub fn rhs_double_support_guards<S: Scalar>(&self, q: &Body<S>, feet: [S; 2]) -> ([S; 6], [f64; 2], f64) {
        match S::double_support_in_lanes(self, q, feet) {
            Some(lanes) => lanes,
            None => {
                let (f, legs, hip) = self.rhs_with_legs(q, &feet);
                (f, [legs[0].unloading().re(), legs[1].unloading().re()], hip.y.re())
            }
        }
    }

    /// [`Model::field`] (short chain) for two legs in two lanes, `None`
    /// where the lanes would not give its bits: a leg outside the hip
    /// angle's fast range ([`crate::scalar::hip_angle_near_vertical`] uses
    /// libm there), or a hip controller other than FMCH and the linear
    /// spring (VPP's torque takes sines and cosines). Each lane is one
    /// leg's [`Model::leg_terms`] and short-chain terms; the accelerations
    /// are then summed leg A first, as the loop of [`Model::field`] does.
    /// With the field, the legs' unloading guards ([`Leg::unloading`], N,
    /// legs A and B) and the hip height (m), as
    /// [`Scalar::double_support_in_lanes`] gives them.
    #[inline(always)]
    pub(crate) fn double_support_lanes(&self, q: &Body<f64>, feet: [f64; 2]) -> Option<([f64; 6], [f64; 2], f64)> {
        let (s, c) = crate::scalar::sin_cos_near_upright(q.phi);
        let y = q.y - s * self.r_h;
        let rc = c * self.r_h;
        let (xa, xb) = ((q.x - feet[0]) - rc, (q.x - feet[1]) - rc);
        let w = crate::scalar::from_upright(q.phi);
        let (psi0, gain, times_force) = self.lanes_torque(y, [xa, xb], w)?;
        let v = F64x2::splat;
        let (dx, dy) = (F64x2::new(xa, xb), v(y));
        let l2 = dx * dx + dy * dy;
        let inv_l2 = v(1.0) / l2;
        let l = l2.sqrt();
        let inv_l = l * inv_l2;
        let f = (v(self.l0) - l) * v(self.k);
        let psi = crate::scalar::hip_angle_fast(dx / dy, w);
        let tau = if times_force { (f * v(gain)) * (psi - v(psi0)) } else { (psi - v(psi0)) * v(gain) };
        let a = f * inv_l;
        let grf_y = a * dy - (tau * inv_l2) * dx;
        let along = (dx * v(c) + dy * v(s)) * v(self.r_h);
        let across = (dx * v(s) - dy * v(c)) * v(self.r_h);
        let kx = (dy * inv_l2) * v(self.inv_m);
        let ky = (dx * inv_l2) * v(self.inv_m);
        let kphi = (v(1.0) + along * inv_l2) * v(self.inv_j);
        // (`array::map` here was not inlined: a call per evaluation.)
        let (fx, fy, fphi) = ((a * dx) * v(self.inv_m), (a * dy) * v(self.inv_m), (a * across) * v(self.inv_j));
        let (fx, fy, fphi) = (fx.to_array(), fy.to_array(), fphi.to_array());
        let (tx, ty, tphi) = ((tau * kx).to_array(), (tau * ky).to_array(), (tau * kphi).to_array());
        let (mut ddx, mut ddy, mut ddphi) = (0.0, -self.g, 0.0);
        for k in 0..2 {
            ddx = (ddx + fx[k]) + tx[k];
            ddy = (ddy + fy[k]) - ty[k];
            ddphi = (ddphi + fphi[k]) + tphi[k];
        }
        let (f, grf_y) = (f.to_array(), grf_y.to_array());
        let unloading = [unloading_guard(f[0], grf_y[0]), unloading_guard(f[1], grf_y[1])];
        Some(([q.vx, q.vy, q.dphi, ddx, ddy, ddphi], unloading, y))
    }

    /// Whether the two-lane double-support fields apply, and the hip
    /// torque's law there: both legs (hip height `y`, leg vectors' `x`
    /// parts `xs`) in the hip angle's fast range for the trunk `w = phi -
    /// pi/2` ([`crate::scalar::hip_angle_is_fast`]), and a torque affine in
    /// the hip angle, `tau = (F gain) (psi - psi0)` (FMCH, `times_force`)
    /// or `(psi - psi0) gain` (the linear spring), as
    /// [`HipController::torque`] computes it. `None` elsewhere (VPP's
    /// torque takes sines and cosines; no torque is the generic field's).
    #[inline(always)]
    fn lanes_torque(&self, y: f64, xs: [f64; 2], w: f64) -> Option<(f64, f64, bool)> {
        use crate::scalar::hip_angle_is_fast;
        if !(hip_angle_is_fast(y, xs[0], w) && hip_angle_is_fast(y, xs[1], w)) {
            return None;
        }
        match self.hip {
            HipController::Fmch { c, psi0 } => Some((psi0, c, true)),
            HipController::Linear { k_hip, psi0 } => Some((psi0, k_hip, false)),
            HipController::Vpp { .. } | HipController::None => None,
        }
    }

    /// Touchdown guard (eq. 6): the height of the swing foot,
    /// `y_h + l0 O_y / |O|`; touchdown where it crosses zero downwards.
    #[inline]
    pub fn swing_foot_height<S: Scalar>(&self, q: &Body<S>) -> S {
        self.swing_foot_height_at(q, self.hip(q).y)
    }

    /// [`Model::swing_foot_height`] with the hip height `yh` already known.
    #[inline]
    pub fn swing_foot_height_at<S: Scalar>(&self, q: &Body<S>, yh: S) -> S {
        yh + self.leg.direction(q.velocity()).y.scale(self.l0)
    }

    /// Where the swing foot lands: `x_h + l0 O_x / |O|`. At the located
    /// touchdown the hip height equals `-l0 O_y / |O|` to the event
    /// tolerance; the foot is placed at `x_h + sqrt(l0^2 - y_h^2)` along the
    /// same side so that the new leg starts exactly at rest length.
    #[inline]
    pub fn touchdown_foot<S: Scalar>(&self, q: &Body<S>) -> S {
        let hip = self.hip(q);
        let ux = self.leg.direction(q.velocity()).x;
        let r2 = S::cst(self.l0 * self.l0) - hip.y * hip.y;
        if r2.re() > 0.0 {
            let dx = r2.sqrt();
            if ux.re() >= 0.0 { hip.x + dx } else { hip.x - dx }
        } else {
            hip.x + ux.scale(self.l0)
        }
    }

    /// Unloading guard of a leg: `min(F, GRF_y)`; the leg leaves the ground
    /// (or, for a stance leg in single support, the model flies) where it
    /// reaches zero (docs/model.md, takeoff rule).
    #[inline]
    pub fn unloading<S: Scalar>(&self, q: &Body<S>, foot: S) -> S {
        self.leg(q, foot).unloading()
    }

    /// Total mechanical energy, J: kinetic, gravitational and the elastic
    /// energy of the legs in contact.
    pub fn energy(&self, q: &Body<f64>, feet: &[f64]) -> f64 {
        let kin = 0.5 * self.m * (q.vx.powi(2) + q.vy.powi(2)) + 0.5 * self.j * q.dphi.powi(2);
        let pot = self.m * self.g * q.y;
        let el: f64 = feet
            .iter()
            .map(|&x| {
                let l = self.leg(q, x).l;
                0.5 * self.k * (self.l0 - l).powi(2)
            })
            .sum();
        kin + pot + el
    }

    /// Power delivered by the hip actuator of leg `i`, W:
    /// `tau (phi' - theta')`, the rate of work into the system.
    pub fn hip_power(&self, q: &Body<f64>, leg: &Leg<f64>, foot: f64) -> f64 {
        let d = leg_vector(self.hip(q), foot);
        Self::power_at(q, leg, d, self.hip_velocity(q))
    }

    /// `tau (phi' - theta')` with `theta' = (d_x y_h' - d_y x_h') / l^2` for
    /// the leg vector `d` and the hip velocity `v_hip`.
    #[inline]
    fn power_at(q: &Body<f64>, leg: &Leg<f64>, d: Vector2<f64>, v_hip: Vector2<f64>) -> f64 {
        let dtheta = d.perp(&v_hip) / (leg.l * leg.l);
        leg.tau * (q.dphi - dtheta)
    }

    /// Each leg with its foot in `feet` and its hip power ([`Model::leg`]
    /// and [`Model::hip_power`] with the trunk's sine and cosine computed
    /// once), handed to `each(k, leg, power)`.
    #[inline]
    pub fn legs_with_power(&self, q: &Body<f64>, feet: &[f64], mut each: impl FnMut(usize, &Leg<f64>, f64)) {
        let (s, c) = crate::scalar::sin_cos_near_upright(q.phi);
        let hip = self.hip_at(q, s, c);
        let v_hip = self.hip_velocity_at(q, s, c);
        for (k, &foot) in feet.iter().enumerate() {
            let leg = self.leg_at(hip, q.phi, foot);
            each(k, &leg, Self::power_at(q, &leg, leg_vector(hip, foot), v_hip));
        }
    }
}

impl Model {
    /// Each leg with its foot in `feet`, handed to `each(k, leg)`: the legs
    /// of [`Model::legs_with_power`] (bit for bit) without the hip velocity
    /// and power.
    #[inline]
    pub fn legs_each(&self, q: &Body<f64>, feet: &[f64], mut each: impl FnMut(usize, &Leg<f64>)) {
        let (s, c) = crate::scalar::sin_cos_near_upright(q.phi);
        let hip = self.hip_at(q, s, c);
        for (k, &foot) in feet.iter().enumerate() {
            each(k, &self.leg_at(hip, q.phi, foot));
        }
    }
}

/// The leg vector from the foot `(foot, 0)` to the hip, m.
#[inline(always)]
fn leg_vector<S: Scalar>(hip: Vector2<S>, foot: S) -> Vector2<S> {
    Vector2::new(hip.x - foot, hip.y)
}

/// A leg and the parts of the vector field's terms that do not depend on
/// its hip torque.
#[derive(Debug, Clone, Copy)]
struct LegTerms<S> {
    leg: Leg<S>,
    /// Leg vector from foot to hip, m.
    d: Vector2<S>,
    /// `F / l`, N/m.
    a: S,
    /// `1 / l^2`, 1/m^2.
    inv_l2: S,
}

/// The state of one leg in contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leg<S> {
    /// Length `l_i`, m.
    pub l: S,
    /// Spring force `F_i = K (l0 - l_i)`, N, compression positive.
    pub f: S,
    /// Leg angle from the horizontal `theta_i = psi_i + phi`, rad (not
    /// wrapped).
    pub theta: S,
    /// Hip angle `psi_i = theta_i - phi`, rad, in (-pi, pi].
    pub psi: S,
    /// Hip torque on the trunk `tau_i`, N m.
    pub tau: S,
    /// Ground reaction force `(GRF_x, GRF_y)` on the body, N (eq. 5).
    pub grf: Vector2<S>,
}

impl<S: Scalar> Leg<S> {
    /// The unloading guard `min(F, GRF_y)` of this leg (docs/model.md, takeoff
    /// rule): it leaves the ground where this reaches zero.
    #[inline]
    pub fn unloading(&self) -> S {
        unloading_guard(self.f, self.grf.y)
    }
}

/// The unloading guard `min(F, GRF_y)` of a leg with spring force `F` and
/// vertical GRF `GRF_y` ([`Leg::unloading`]; the two-lane double-support
/// fields take it per lane). On dual numbers the comparison is of the
/// values.
#[inline(always)]
fn unloading_guard<S: Scalar>(f: S, grf_y: S) -> S {
    if f < grf_y { f } else { grf_y }
}

/// Wraps an angle to (-pi, pi].
#[inline]
pub fn wrap_angle<S: Scalar>(a: S) -> S {
    let v = a.re();
    if v > PI {
        a - S::cst(2.0 * PI)
    } else if v <= -PI {
        a + S::cst(2.0 * PI)
    } else {
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::HipKind;

    fn model(hip: HipKind) -> Model {
        Model::new(&Params { hip, ..Default::default() })
    }

    #[test]
    fn grf_by_hand_vertical_leg() {
        // Upright trunk, hip straight above the foot at 0.95 m: l = 0.95,
        // F = K * 0.05 = 40*80*9.81*0.05 = 1569.6 N; psi = 0, so FMCH and
        // VPP (gamma = 0) give no torque and the GRF is purely vertical.
        let r_h = 0.1;
        let q = Body::from([0.0, 0.95 + r_h, PI / 2.0, 1.0, 0.0, 0.0]);
        for hip in [HipKind::Fmch, HipKind::Vpp, HipKind::None] {
            let leg = model(hip).leg(&q, 0.0);
            assert!((leg.l - 0.95).abs() < 1e-14);
            assert!((leg.f - 1569.6).abs() < 1e-9, "{}", leg.f);
            assert!(leg.psi.abs() < 1e-15 && leg.tau.abs() < 1e-12);
            assert!(leg.grf.x.abs() < 1e-9 && (leg.grf.y - 1569.6).abs() < 1e-9);
        }
    }

    #[test]
    fn grf_by_hand_inclined_leg_fmch() {
        // Foot 0.3 m behind the hip, hip 0.9 m high, trunk upright.
        // l = sqrt(0.09 + 0.81) = sqrt(0.9); F = K (1 - l);
        // psi = atan2(0.9, 0.3) - pi/2 = -atan(1/3); tau = c F psi;
        // GRF_x = F 0.3/l + tau 0.9/l^2, GRF_y = F 0.9/l - tau 0.3/l^2.
        let q = Body::from([0.0, 1.0, PI / 2.0, 1.0, 0.0, 0.0]);
        let m = model(HipKind::Fmch);
        let leg = m.leg(&q, -0.3);
        let l = 0.9f64.sqrt();
        let k = 40.0 * 80.0 * 9.81;
        let f = k * (1.0 - l);
        let psi = -(1.0f64 / 3.0).atan();
        let tau = 0.26 * f * psi;
        assert!((leg.psi - psi).abs() < 1e-14);
        assert!((leg.tau - tau).abs() < 1e-10);
        assert!((leg.grf.x - (f * 0.3 / l + tau * 0.9 / 0.9)).abs() < 1e-9);
        assert!((leg.grf.y - (f * 0.9 / l - tau * 0.3 / 0.9)).abs() < 1e-9);
        // The leg is massless: the GRF's moment about the hip equals the
        // hip torque, (x_foot - x_h) GRF_y + y_h GRF_x = tau.
        let moment = (-0.3) * leg.grf.y + 0.9 * leg.grf.x;
        assert!((moment - tau).abs() < 1e-9);
    }

    #[test]
    fn linear_spring_torque_without_force() {
        // At rest length (touchdown) F = 0: FMCH gives no torque, the linear
        // spring gives k_hip (psi - psi0).
        let q = Body::from([0.0, 0.9, PI / 2.0, 1.0, 0.0, 0.0]);
        let foot = 0.6; // l = sqrt(0.36 + 0.64) = 1 = l0
        let fm = model(HipKind::Fmch).leg(&q, foot);
        assert!(fm.f.abs() < 1e-9 && fm.tau.abs() < 1e-9);
        let lin = model(HipKind::Linear).leg(&q, foot);
        let psi = 0.8f64.atan2(-0.6) - PI / 2.0;
        assert!((lin.tau - 200.0 * psi).abs() < 1e-9);
    }

    #[test]
    fn both_groupings_of_the_field_agree() {
        // The short-chain grouping (values) and the few-operations grouping
        // (dual numbers) are the same sums of eq. 3-4 in another order:
        // equal to rounding, for each controller, one and two legs, legs
        // within and beyond the fast hip angle's range.
        for hip in [HipKind::Fmch, HipKind::Linear, HipKind::Vpp, HipKind::None] {
            let m = model(hip);
            for k in 0..50 {
                let s = k as f64 / 49.0;
                let q = Body::from([0.1 * s, 0.95 + 0.1 * s, 1.45 + 0.25 * s, 1.1, -0.2 + 0.3 * s, 0.4 - s]);
                for feet in [vec![-0.4 + 0.6 * s], vec![-0.3 + 0.2 * s, 0.2 + 0.5 * s]] {
                    let (a, ha) = m.field(&q, &feet, true, |_, _| {});
                    let (b, hb) = m.field(&q, &feet, false, |_, _| {});
                    assert_eq!(ha, hb);
                    for i in 0..6 {
                        let tol = 1e-13 * (1.0 + a[i].abs().max(b[i].abs()));
                        assert!((a[i] - b[i]).abs() <= tol, "{hip:?} {feet:?} [{i}]: {} vs {}", a[i], b[i]);
                    }
                }
            }
        }
    }

    /// The double-support cases of the lane tests, handed to `each(model,
    /// s, state, feet)` with `s` in [0, 1]: every hip controller; trunks
    /// and legs within the hip angle's fast range, at its edges and beyond
    /// it (where the lanes hand over to the generic field), the legs in
    /// either order. `each` says whether the lanes took the case; both
    /// paths must be taken.
    fn double_support_cases(mut each: impl FnMut(&Model, f64, [f64; 6], [f64; 2]) -> bool) {
        let mut lanes = 0;
        for hip in [HipKind::Fmch, HipKind::Linear, HipKind::Vpp, HipKind::None] {
            let m = model(hip);
            for i in 0..=40 {
                let s = i as f64 / 40.0;
                for phi in [1.2, 1.45 + 0.25 * s, PI / 2.0, 1.7, -0.5, 3.8] {
                    let state = [0.05 * s, 0.9 + 0.15 * s, phi, 1.1 - 0.3 * s, -0.2 + 0.3 * s, 0.4 - s];
                    for feet in [[-0.35 + 0.3 * s, 0.1 + 0.4 * s], [0.3 - 0.5 * s, -0.25], [-0.6, 0.55], [-0.41, 0.5]] {
                        lanes += usize::from(each(&m, s, state, feet));
                    }
                }
            }
        }
        // FMCH and the linear spring in range take the lanes; the rest
        // hands over.
        assert!(lanes > 500 && lanes < 2 * 41 * 6 * 4, "{lanes} evaluations in lanes");
    }

    #[test]
    fn double_support_lanes_give_the_fields_bits() {
        // The two-lane double-support field and guards against the generic
        // field (`rhs`, `rhs_with_legs`), bit for bit.
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        double_support_cases(|m, _, state, feet| {
            let q = Body::from(state);
            let want = m.rhs(&q, &feet);
            assert_eq!(bits(&m.rhs_double_support(&q, feet)), bits(&want), "{:?} {q:?} {feet:?}", m.hip);
            let (f, legs, hip_at) = m.rhs_with_legs(&q, &feet);
            let (g, unloading, yh) = m.rhs_double_support_guards(&q, feet);
            assert_eq!(bits(&g), bits(&f));
            assert_eq!(
                bits(&unloading),
                bits(&[legs[0].unloading(), legs[1].unloading()]),
                "{:?} {q:?} {feet:?}",
                m.hip
            );
            assert_eq!(yh.to_bits(), hip_at.y.to_bits());
            m.double_support_lanes(&q, feet).is_some()
        });
    }

    #[test]
    fn double_support_lanes_give_the_dual_fields_bits() {
        // The same on dual numbers (the variational equations: every state
        // and foot B carry a row of sensitivities), values and derivative
        // parts bit for bit against the generic field.
        use crate::scalar::Dual;
        let bits = |v: &[Dual<5>; 6]| {
            v.iter().flat_map(|x| std::iter::once(x.v).chain(x.d)).map(f64::to_bits).collect::<Vec<_>>()
        };
        let row = |seed: f64| std::array::from_fn::<f64, 5, _>(|j| (seed * (j as f64 + 1.3)).sin());
        double_support_cases(|m, s, state, [a, b]| {
            let q = Body::from(std::array::from_fn::<Dual<5>, 6, _>(|k| Dual::new(state[k], row(k as f64 + s))));
            let feet = [Dual::cst(a), Dual::new(b, row(7.0 + s))];
            let want = m.rhs(&q, &feet);
            assert_eq!(bits(&m.rhs_double_support(&q, feet)), bits(&want), "{:?} {state:?} {a} {b}", m.hip);
            m.double_support_lanes_dual(&q, feet).is_some()
        });
    }

    #[test]
    fn rhs_is_translation_invariant() {
        let m = model(HipKind::Fmch);
        let q = Body::from([0.2, 1.05, 1.5, 1.0, -0.1, 0.05]);
        let a = m.rhs(&q, &[0.0, 0.5]);
        let mut q2 = q;
        q2.x += 7.3;
        let b = m.rhs(&q2, &[7.3, 7.8]);
        for i in 0..6 {
            assert!((a[i] - b[i]).abs() < 1e-9, "{i}");
        }
    }
}
