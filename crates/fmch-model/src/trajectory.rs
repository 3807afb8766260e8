//! Sampling a walk's trajectory on a uniform time grid (plus every phase
//! boundary), with the per-leg forces, angles and torques a plot or a
//! table needs. No I/O here: the command-line tool writes the samples.

use crate::dynamics::{Body, Model};
use crate::integrator::Segment;
use crate::walk::{Phase, StepContext, WalkObserver};
use nalgebra::Vector2;

/// One leg at one instant. Quantities of a leg in the air are `NaN` for its
/// geometry and 0 for its forces and torque (a massless swing leg carries
/// none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegSample {
    /// In contact with the ground.
    pub contact: bool,
    /// Foot position, m (`NaN` in the air).
    pub foot_x: f64,
    /// Leg length, m (`NaN` in the air).
    pub length: f64,
    /// Spring force, N, compression positive.
    pub force: f64,
    /// Hip angle `psi`, rad (`NaN` in the air).
    pub psi: f64,
    /// Hip torque on the trunk, N m.
    pub torque: f64,
    /// Horizontal GRF, N.
    pub grf_x: f64,
    /// Vertical GRF, N.
    pub grf_y: f64,
    /// Hip actuator power, W.
    pub hip_power: f64,
}

impl LegSample {
    const AIR: LegSample = LegSample {
        contact: false,
        foot_x: f64::NAN,
        length: f64::NAN,
        force: 0.0,
        psi: f64::NAN,
        torque: 0.0,
        grf_x: 0.0,
        grf_y: 0.0,
        hip_power: 0.0,
    };
}

/// The model's state at one instant, in the walk's global frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryPoint {
    /// Time, s.
    pub t: f64,
    /// Step number.
    pub step: usize,
    /// Phase of the step.
    pub phase: Phase,
    /// CoM and trunk state.
    pub q: Body<f64>,
    /// Hip position `(x_h, y_h)`, m.
    pub hip: Vector2<f64>,
    /// Legs 1 and 2 (global labels; they alternate as stance leg).
    pub legs: [LegSample; 2],
}

/// A [`WalkObserver`] that samples the trajectory every `dt` seconds and at
/// every phase start and end.
#[derive(Debug, Clone)]
pub struct TrajectoryRecorder {
    model: Model,
    dt: f64,
    next_t: f64,
    /// The samples, in time order.
    pub points: Vec<TrajectoryPoint>,
}

impl TrajectoryRecorder {
    /// Samples every `dt` s (clamped to at least 1e-5 s).
    pub fn new(model: Model, dt: f64) -> Self {
        Self { model, dt: dt.max(1e-5), next_t: 0.0, points: Vec::new() }
    }

    fn push(&mut self, ctx: &StepContext, phase: Phase, feet: [Option<f64>; 2], t_local: f64, q_local: &Body<f64>) {
        let mut q = *q_local;
        q.x += ctx.x_offset;
        let mut legs = [LegSample::AIR; 2];
        for (i, foot) in feet.iter().enumerate() {
            if let Some(x) = *foot {
                let leg = self.model.leg(q_local, x);
                legs[(ctx.leg_a + i) % 2] = LegSample {
                    contact: true,
                    foot_x: x + ctx.x_offset,
                    length: leg.l,
                    force: leg.f,
                    psi: leg.psi,
                    torque: leg.tau,
                    grf_x: leg.grf.x,
                    grf_y: leg.grf.y,
                    hip_power: self.model.hip_power(q_local, &leg, x),
                };
            }
        }
        let hip = self.model.hip(&q);
        self.points.push(TrajectoryPoint { t: t_local + ctx.t_offset, step: ctx.index, phase, q, hip, legs });
    }
}

impl WalkObserver for TrajectoryRecorder {
    fn phase_start(&mut self, ctx: &StepContext, phase: Phase, feet: [Option<f64>; 2], t: f64, q: &Body<f64>) {
        self.push(ctx, phase, feet, t, q);
        let tg = t + ctx.t_offset;
        if self.next_t <= tg {
            self.next_t = ((tg / self.dt).floor() + 1.0) * self.dt;
        }
    }
    fn segment(&mut self, ctx: &StepContext, phase: Phase, feet: [Option<f64>; 2], seg: &Segment<6>) {
        let end = seg.t_end + ctx.t_offset;
        while self.next_t < end {
            let tl = self.next_t - ctx.t_offset;
            let q = seg.eval(tl).into();
            self.push(ctx, phase, feet, tl, &q);
            self.next_t += self.dt;
        }
        // The last segment of a phase ends at its event: record it.
        if seg.t_end < seg.t0 + seg.h {
            let q = seg.eval(seg.t_end).into();
            self.push(ctx, phase, feet, seg.t_end, &q);
        }
    }
}
