//! `fmch`: a parameter-space stability explorer for the BTSLIP walking
//! model with the FMCH hip controller.
//!
//! Subcommands:
//!
//! * `simulate` ([`simulate`]): walk a number of steps, print a per-step
//!   table, write the trajectory to Parquet and draw the paper's Fig. 3.
//! * `fixed-point` ([`fixed_point_cmd`]): the periodic gait at a speed, its
//!   Floquet multipliers and stability (text or `--json`).
//! * `continue` ([`continue_cmd`]): follow the gait family in speed to a
//!   Parquet table and a multiplier plot.
//! * `sweep` ([`sweep_cmd`]): parameter grids to Parquet (gaits, basins,
//!   survival), with default plots.
//! * `plot` ([`plot_cmd`]): heatmaps, basin maps and continuation curves
//!   from results, as PNG.
//! * `compare` ([`compare_cmd`]): FMCH against the linear hip spring, per
//!   speed, from a fixed-points and a basin sweep.
//! * `vpp-fit` ([`vpp_fit_cmd`]): c, psi0 and the virtual pivot point from
//!   single-support data (eq. 12, 18, 19).
//!
//! Model flags are shared through [`args::ModelArgs`] and
//! [`args::InitialArgs`]. Exit codes ([`error`]): 0 on success (a gait that
//! fails is a result, not an error), 2 for user errors (bad flag values,
//! invalid parameters, unreadable config files), 1 for anything else.

mod args;
mod compare_cmd;
mod continue_cmd;
mod error;
mod fixed;
mod fixed_point_cmd;
mod output;
mod plot;
mod plot_cmd;
mod simulate;
mod sweep_cmd;
mod vpp_fit_cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Stability explorer for the BTSLIP walking model with the FMCH hip
/// controller (Sharbafi & Seyfarth).
#[derive(Debug, Parser)]
#[command(name = "fmch", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The subcommands.
// Parsed once per process: the size of the largest variant does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
enum Command {
    /// Walk the model from a mid-stance state and report every step
    Simulate(simulate::SimulateArgs),
    /// Find the periodic gait at a section speed, its multipliers and stability
    FixedPoint(fixed_point_cmd::FixedPointArgs),
    /// Follow the gait family in speed; write a table and a multiplier plot
    Continue(continue_cmd::ContinueArgs),
    /// Sweep a parameter grid and write one row per point to Parquet
    Sweep(sweep_cmd::SweepArgs),
    /// Estimate FMCH's c, psi0 and the virtual pivot point from single-support data
    VppFit(vpp_fit_cmd::VppFitArgs),
    /// Draw a sweep's results (heatmaps, basin maps) or a continuation table as PNG
    Plot(plot_cmd::PlotArgs),
    /// FMCH against the linear hip spring per speed, from a fixed-points (and a basin) sweep
    Compare(compare_cmd::CompareArgs),
}

fn main() -> ExitCode {
    // Usage errors from clap print their own message and exit with 2;
    // --help and --version exit with 0.
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate(args) => simulate::run(args),
        Command::FixedPoint(args) => fixed_point_cmd::run(args),
        Command::Continue(args) => continue_cmd::run(args),
        Command::Sweep(args) => sweep_cmd::run(args),
        Command::VppFit(args) => vpp_fit_cmd::run(args),
        Command::Plot(args) => plot_cmd::run(args),
        Command::Compare(args) => compare_cmd::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", error::one_line(&err));
            ExitCode::from(error::exit_code(&err))
        }
    }
}
