//! # fmch-poincare: periodic gaits of the FMCH walking model
//!
//! A researcher's first question about a parameter set is "is there a
//! periodic gait, and is it stable?". This crate answers it on top of
//! [`fmch_model`].
//!
//! ## Find a gait
//!
//! ```
//! use fmch_model::Params;
//! use fmch_poincare::{FixedPointOptions, NewtonStatus, Seed, find_fixed_point};
//! let fp = find_fixed_point(&Params::default(), 1.0, &Seed::Paper, &FixedPointOptions::default()).unwrap();
//! assert_eq!(fp.status, NewtonStatus::Converged);
//! assert!(fp.stable && fp.residual < 1e-9);
//! ```
//!
//! ## Modules
//!
//! * [`map`]: the step map [`StepMap`] on the mid-stance section and its
//!   finite-difference Jacobian.
//! * [`variational`]: the exact Jacobian from the variational equations with
//!   saltation matrices.
//! * [`fixed_point`]: damped Newton in the family (speed prescribed) and
//!   isolated formulations, multipliers, probes of failed solves.
//! * [`search`]: the thorough multi-start gait search used by every command.
//! * [`basin`]: iterating the map until a trajectory settles, walks on or
//!   fails; the smallest perturbation that makes a gait fail.
//! * [`continuation`]: following the gait family in speed or in a model
//!   parameter at a fixed speed, passing folds, with detection of
//!   multipliers leaving the unit circle.
//! * [`linalg`]: the faer calls (LU, QR least squares, eigenvalues).
//! * [`types`]: options and results.
//!
//! ## Reference
//! M. A. Sharbafi and A. Seyfarth, "FMCH: a new model for human-like postural
//! control in walking"; `docs/model.md` for what is known about the map.

#![warn(missing_docs)]
// Numerical kernels index several fixed-size arrays in lockstep; index
// loops say that more plainly than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod basin;
pub mod continuation;
pub mod fixed_point;
pub mod linalg;
pub mod map;
pub mod search;
pub mod types;
pub mod variational;

pub use continuation::{
    Continuation, ContinuationOptions, ContinuationPoint, Crossing, CrossingKind, Fold, Parameter, continue_along,
    continue_in_parameter, continue_in_speed,
};
pub use fixed_point::{Multipliers, Seed, Solver, find_fixed_point, floquet_multipliers, has_gait_family, newton};
pub use map::StepMap;
pub use search::{
    FoundGait, GaitSearch, SAME_GAIT_TOL, STAGES, SearchEffort, SearchOptions, SearchOutcome, SearchProfile, SeedGrid,
    SeedSource, StageWork, same_gait, search_gaits,
};
pub use types::*;
