//! Integration tolerances and the failure limits of a step.

use crate::integrator::{IntegratorError, IntegratorOptions};
use crate::params::ParamError;
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_2;

/// Bounds beyond which a step counts as failed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    /// Lowest hip height before the model counts as fallen, m, in
    /// [0, l0); default 0.5.
    pub y_h_min: f64,
    /// Largest trunk deviation from upright `|phi - pi/2|`, rad, in
    /// (0, pi/2]; default 1.0.
    pub trunk_max: f64,
    /// Longest step (mid-stance to mid-stance), s, > 0; default 5.
    pub t_max: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self { y_h_min: 0.5, trunk_max: 1.0, t_max: 5.0 }
    }
}

/// Integrator options and failure limits.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimOptions {
    /// Integrator tolerances.
    pub integrator: IntegratorOptions,
    /// Failure limits.
    pub limits: Limits,
}

impl SimOptions {
    /// Options with the given relative tolerance and the same absolute
    /// tolerance (the state components are of order one in SI units).
    pub fn with_rtol(rtol: f64) -> Self {
        let mut o = Self::default();
        o.integrator.rtol = rtol;
        o.integrator.atol = rtol;
        o
    }
    /// Options with the given relative and absolute tolerances.
    pub fn with_tolerances(rtol: f64, atol: f64) -> Self {
        let mut o = Self::with_rtol(rtol);
        o.integrator.atol = atol;
        o
    }
    /// These options with `rtol` and `atol` each raised to at least `tol`
    /// (never tightened): the looser integration of walks, screening and
    /// loose Newton solves.
    pub fn loosened(&self, tol: f64) -> Self {
        let mut o = *self;
        o.integrator.rtol = tol.max(o.integrator.rtol);
        o.integrator.atol = tol.max(o.integrator.atol);
        o
    }
    /// Checks the limits and the integrator options.
    pub fn validate(&self, l0: f64) -> Result<(), ParamError> {
        let lim = &self.limits;
        let bad = |field: &str, value: f64, expected: &str| ParamError {
            field: field.into(),
            value,
            expected: expected.into(),
        };
        if !(lim.y_h_min >= 0.0 && lim.y_h_min < l0) {
            return Err(bad("limits.y_h_min", lim.y_h_min, "in [0, l0)"));
        }
        if !(lim.trunk_max > 0.0 && lim.trunk_max <= FRAC_PI_2) {
            return Err(bad("limits.trunk_max", lim.trunk_max, "in (0, pi/2]"));
        }
        if !(lim.t_max > 0.0 && lim.t_max.is_finite()) {
            return Err(bad("limits.t_max", lim.t_max, "finite and > 0"));
        }
        self.integrator.validate().map_err(|e| match e {
            IntegratorError::BadOption { field, why } => {
                let v = match field {
                    "rtol" => self.integrator.rtol,
                    "atol" => self.integrator.atol,
                    "h_max" => self.integrator.h_max,
                    "h_min" => self.integrator.h_min,
                    "event_tol" => self.integrator.event_tol,
                    "max_steps" => self.integrator.max_steps as f64,
                    _ => f64::NAN,
                };
                bad(&format!("integrator.{field}"), v, why)
            }
            other => bad("integrator", f64::NAN, &other.to_string()),
        })
    }
}
