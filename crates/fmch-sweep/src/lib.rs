//! # fmch-sweep: parallel, resumable parameter sweeps to Parquet
//!
//! Explores the parameter space of the FMCH walking model: a TOML spec
//! names axes over any model parameter (and the section speed), the hip
//! controllers and the analysis; the driver computes every point with rayon
//! and streams the rows to Parquet part files that pandas, polars, DuckDB
//! and MATLAB read.
//!
//! ## Run a sweep
//!
//! ```no_run
//! use fmch_sweep::{NoProgress, RunOptions, Spec, run};
//! let spec = Spec::from_file("sweeps/paper-table2.toml")?;
//! let summary = run(&spec, &RunOptions { threads: Some(2), ..Default::default() }, &NoProgress)?;
//! println!("{summary}");
//! # Ok::<(), fmch_sweep::SweepError>(())
//! ```
//!
//! Killed runs resume where they stopped and give the same table; a changed
//! spec on an existing folder is refused unless `fresh` is set. `shard`
//! splits the parts among SLURM array tasks writing into one folder.
//!
//! ## Estimate a virtual pivot point
//!
//! ```
//! use fmch_sweep::vpp::{Sample, VppOptions, estimate_vpp, fmch_for_vpp};
//! // FMCH torques that approximate a VPP 0.3 m above the CoM, 0.05 rad
//! // off the trunk axis (eq. 11, 13, 16), with legs of 0.98 m.
//! let (c, psi0) = fmch_for_vpp(0.3, 0.05, 0.1, 0.98);
//! let samples: Vec<Sample> = (0..50)
//!     .map(|i| {
//!         let (psi, force) = (-0.2 + 0.008 * i as f64, 800.0);
//!         Sample { t: 1e-3 * i as f64, psi, tau: c * force * (psi - psi0), force, length: 0.98 }
//!     })
//!     .collect();
//! let e = estimate_vpp(&samples, &VppOptions { r_h: 0.1, ..Default::default() })?;
//! assert!((e.r_vpp.unwrap().value - 0.3).abs() < 1e-9 && (e.gamma.unwrap().value - 0.05).abs() < 1e-9);
//! # Ok::<(), fmch_sweep::vpp::VppError>(())
//! ```
//!
//! ## Modules
//!
//! * [`spec`]: the TOML format ([`Spec`], [`Axis`], [`Sample`],
//!   [`Analysis`]) and its validation ([`SpecError`] names file and key).
//! * [`sample`]: seeded Latin hypercube and Halton samples of a box.
//! * [`plan`]: the canonical order of points, chunks (warm-start runs along
//!   the fastest axis) and parts (one Parquet file each).
//! * [`analysis`]: the `fixed-points` and `survival` analyses and their rows.
//! * [`table`]: the output schemas, every column with its unit.
//! * [`rows`]: typed rows ([`row_struct!`]): a table declared once as a
//!   struct, its Arrow schema and column builders generated from it.
//! * [`basin`]: basins of attraction (`analysis = "basin"`): maps of initial
//!   states around a gait, refinement, fractions with standard errors,
//!   basin entropy, `_basins.parquet`; critical perturbations
//!   (`[robustness]`).
//! * [`output`]: atomic part files, manifests, shards.
//! * [`points`]: `_points.parquet`, one row per point of a `fixed-points`
//!   sweep.
//! * [`run`](mod@run): the driver ([`run()`], [`RunOptions`], [`Summary`],
//!   [`Progress`]).
//! * [`hash`]: FNV-1a 64 of the spec's canonical form.
//! * [`vpp`]: estimating the virtual pivot point from single-support data
//!   with FMCH (eq. 12, 18, 19): least squares of `tau / F` against `psi`,
//!   standard errors by the delta method, flagged fits ([`VppEstimate`],
//!   [`FitStatus`]). No I/O; `fmch vpp-fit` reads the files.
//! * [`heatmap`]: shaping tables into pictures without I/O (`--where`
//!   filters, pivots onto two axes, reductions, colour scales, basin maps,
//!   continuation curves) for `fmch plot`.
//! * [`compare`]: FMCH against the linear hip spring per speed (stable
//!   fraction, best multiplier, critical perturbations, torque jumps, basin
//!   at the matched point) from sweep tables, without I/O, for `fmch
//!   compare`.
//!
//! The output schema with units is documented in the repository's README.
//!
//! ## Reference
//! M. A. Sharbafi and A. Seyfarth, "FMCH: a new model for human-like postural
//! control in walking" (parameter ranges of Table II).

#![warn(missing_docs)]

pub mod analysis;
pub mod basin;
pub mod compare;
pub mod error;
pub mod flood;
pub mod hash;
pub mod heatmap;
pub mod output;
pub mod plan;
pub mod points;
pub mod rows;
pub mod run;
pub mod sample;
pub mod spec;
pub mod table;
pub mod vpp;

pub use analysis::Counts;
pub use error::{SpecError, SweepError};
pub use output::{Manifest, Shard, TOOL_VERSION};
pub use plan::{Plan, Point};
pub use run::{DryRun, NoProgress, Progress, RunOptions, Summary, dry_run, run};
pub use sample::SampleMethod;
pub use spec::{Analysis, Axis, Branches, Layout, Sample, Spec};
pub use vpp::{FitStatus, VppEstimate, VppOptions, estimate_vpp};
