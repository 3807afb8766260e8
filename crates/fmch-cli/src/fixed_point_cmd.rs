//! `fmch fixed-point`: find the periodic gait of one parameter set at a
//! section speed, with its Floquet multipliers, and print it (text or JSON).

use crate::args::{InitialArgs, ModelArgs, describe_param_error};
use crate::error::user;
use crate::output::json_num as num;
use crate::output::print_stdout;
use clap::{Args, ValueEnum};
use fmch_model::SectionState;
use fmch_poincare::{
    FixedPoint, FixedPointMode, FixedPointOptions, GaitSearch, JacobianMethod, NewtonStatus, SearchOptions, SeedSource,
    search_gaits,
};
use std::fmt::Write as _;

/// The Jacobian method, as a flag value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum JacobianArg {
    /// Variational equations with saltation matrices.
    Variational,
    /// Central finite differences.
    Fd,
}

/// The formulation, as a flag value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModeArg {
    /// Family when the hip rest angle is zero, isolated otherwise.
    Auto,
    /// Speed prescribed, four unknowns.
    Family,
    /// Five unknowns.
    Isolated,
}

/// Newton options shared by `fixed-point` and `continue`.
#[derive(Debug, Clone, Args)]
pub struct NewtonArgs {
    /// Convergence tolerance on the largest component of P(z) - z, in (0, 1)
    #[arg(long, default_value_t = 1e-9)]
    pub tol: f64,
    /// Newton iteration limit, 1 to 1000
    #[arg(long, default_value_t = 20)]
    pub max_iter: usize,
    /// How DP is computed
    #[arg(long, value_enum, default_value_t = JacobianArg::Variational)]
    pub jacobian: JacobianArg,
    /// Fixed-point formulation
    #[arg(long, value_enum, default_value_t = ModeArg::Auto)]
    pub mode: ModeArg,
}

impl NewtonArgs {
    /// Newton options with the integrator options of the model flags (the
    /// solver's default tolerance 1e-10 unless --rtol/--atol are given).
    pub fn options(&self, model: &ModelArgs, sim: fmch_model::SimOptions) -> FixedPointOptions {
        let mut o = FixedPointOptions { tol: self.tol, max_iter: self.max_iter, ..Default::default() };
        let mut sim = sim;
        if model.rtol.is_none() {
            sim.integrator.rtol = o.sim.integrator.rtol;
        }
        if model.atol.is_none() {
            sim.integrator.atol = o.sim.integrator.atol;
        }
        o.sim = sim;
        o.jacobian = match self.jacobian {
            JacobianArg::Variational => JacobianMethod::Variational,
            JacobianArg::Fd => JacobianMethod::FiniteDifference,
        };
        o.mode = match self.mode {
            ModeArg::Auto => FixedPointMode::Auto,
            ModeArg::Family => FixedPointMode::Family,
            ModeArg::Isolated => FixedPointMode::Isolated,
        };
        o
    }
}

/// Arguments of `fmch fixed-point`.
#[derive(Debug, Clone, Args)]
pub struct FixedPointArgs {
    /// Model parameters, options and the config file.
    #[command(flatten)]
    pub model: ModelArgs,
    /// The seed state; its `--vx` (alias `--speed`, default 1 m/s) is the
    /// section speed of the gait sought.
    #[command(flatten)]
    pub initial: InitialArgs,
    /// Newton options.
    #[command(flatten)]
    pub newton: NewtonArgs,
    /// Steps walked from the seed before Newton starts, 0 to 10000
    #[arg(long, default_value_t = 30)]
    pub seed_steps: usize,
    /// Newton solves from the search's seed grid at most (0: no grid), 0 to 10000
    #[arg(long, default_value_t = SearchOptions::default().grid_starts)]
    pub grid_starts: usize,
    /// Print one JSON object instead of text
    #[arg(long)]
    pub json: bool,
}

/// Runs `fmch fixed-point`: the gait search at one point (a user's seed,
/// given by any of `--y-h`, `--vy`, `--phi`, `--dphi` or `[initial]`, is
/// tried first), every gait found printed, stable ones first.
pub fn run(args: FixedPointArgs) -> anyhow::Result<()> {
    let (params, sim, z0) = args.model.resolve_with_initial(&args.initial)?;
    let mut opts = args.newton.options(&args.model, sim);
    opts.seed_steps = args.seed_steps;
    let speed = z0.vx;
    let mut search = SearchOptions { fixed_point: opts, ..SearchOptions::default() };
    search.grid_starts = args.grid_starts;
    let has_user_seed = z0 != (SectionState { vx: speed, ..SectionState::default() });
    let seeds: Vec<(SeedSource, SectionState)> = if has_user_seed { vec![(SeedSource::User, z0)] } else { vec![] };
    let t0 = std::time::Instant::now();
    let found = search_gaits(&params, speed, &seeds, &search).map_err(|e| {
        let flag = match e.field.as_str() {
            "grid_starts" => "--grid-starts".to_string(),
            f => format!("--{}", f.replace('_', "-")),
        };
        user(describe_param_error("value", &e, &flag))
    })?;
    let wall = t0.elapsed().as_secs_f64();
    if args.json {
        let mut v = search_json(&found, wall);
        // What it ran with, so that the output reproduces itself.
        v["tool_version"] = serde_json::json!(env!("CARGO_PKG_VERSION"));
        v["params"] = serde_json::to_value(params)?;
        v["initial"] = serde_json::to_value(z0)?;
        v["options"] = serde_json::to_value(search)?;
        print_stdout(&format!("{}\n", serde_json::to_string_pretty(&v)?));
    } else {
        print_stdout(&search_text(&found, wall));
    }
    Ok(())
}

/// The speed drift per step for people: `+0.00700 m/s per step`, or why
/// there is none (no step completed), never `NaN`.
fn drift_text(d: f64) -> String {
    if d.is_finite() { format!("{d:+.5} m/s per step") } else { "unknown (no step completed)".to_string() }
}

/// The JSON object of a search: the top-level fields are those of the
/// first gait (stable first), or of the best failed attempt when there is
/// none; `gaits` lists every gait, `search` what was tried.
pub fn search_json(s: &GaitSearch, wall: f64) -> serde_json::Value {
    let gaits = s.gaits_stable_first();
    let mut top = match (gaits.first(), &s.best_attempt) {
        (Some(g), _) => json(&g.fixed_point, s.speed, wall),
        (None, Some((_, fp))) => json(fp, s.speed, wall),
        (None, None) => serde_json::json!({ "speed": s.speed, "wall_time_s": wall }),
    };
    let e = &s.effort;
    top["status"] = serde_json::json!(if gaits.is_empty() { s.outcome.name() } else { "converged" });
    top["seed"] = serde_json::json!(
        gaits.first().map(|g| g.source.name()).or(s.best_attempt.as_ref().map(|(src, _)| src.name()))
    );
    top["n_gaits"] = serde_json::json!(gaits.len());
    top["gaits"] = serde_json::Value::Array(
        gaits
            .iter()
            .map(|g| {
                let mut v = json(&g.fixed_point, s.speed, wall);
                v["seed"] = serde_json::json!(g.source.name());
                v
            })
            .collect(),
    );
    if gaits.is_empty() {
        top["failure_reason"] = serde_json::json!(s.failure.map(|r| r.name()));
        top["best_status"] = serde_json::json!(s.best_attempt.as_ref().map(|(_, fp)| fp.status.name()));
        top["evidence"] = serde_json::json!({
            "steps_survived": s.walk.steps_survived,
            "failure": s.walk.failure.map(|r| r.name()),
            "speed_drift_per_step": num(s.walk.speed_drift_per_step),
        });
    }
    top["search"] = serde_json::json!({
        "outcome": s.outcome.name(),
        "seeds": e.seeds,
        "neighbours": e.neighbours,
        "screened_out": e.screened_out,
        "newton_starts": e.newton_starts,
        "map_evaluations": e.map_evaluations,
        "rhs_evaluations": e.rhs_evaluations,
        "description": s.describe_failure(),
    });
    top["map_evaluations"] = serde_json::json!(e.map_evaluations);
    top["rhs_evaluations"] = serde_json::json!(e.rhs_evaluations);
    top
}

/// The text report of a search: every gait, stable first, then what was
/// tried.
fn search_text(s: &GaitSearch, wall: f64) -> String {
    let gaits = s.gaits_stable_first();
    let mut out = String::new();
    if gaits.is_empty() {
        let _ = writeln!(out, "no gait at section speed {} m/s", s.speed);
        if let Some((src, fp)) = &s.best_attempt {
            let _ = writeln!(out, "best failed attempt (from the {} seed):", src.name());
            out.push_str(&text(fp, s.speed));
        }
        let e = s.walk;
        let _ = writeln!(
            out,
            "  walk        from the paper's seed: survived {} steps{}; speed drift {}",
            e.steps_survived,
            e.failure.map(|r| format!(" and ended: {r}")).unwrap_or_default(),
            drift_text(e.speed_drift_per_step)
        );
    }
    for (k, g) in gaits.iter().enumerate() {
        let _ = writeln!(out, "gait {} of {} (found from the {} seed):", k + 1, gaits.len(), g.source.name());
        out.push_str(&text(&g.fixed_point, s.speed));
    }
    let e = &s.effort;
    let _ = writeln!(
        out,
        "search      {}: {} seeds ({} failed their first step), {} Newton solves, {} map evaluations, {} \
         right-hand-side evaluations, {:.2} ms",
        s.outcome.name(),
        e.seeds,
        e.screened_out,
        e.newton_starts,
        e.map_evaluations,
        e.rhs_evaluations,
        wall * 1e3
    );
    if gaits.is_empty() {
        let _ = writeln!(out, "  {}", s.describe_failure());
    }
    out
}

/// The JSON object of a result.
pub fn json(fp: &FixedPoint, speed: f64, wall: f64) -> serde_json::Value {
    let pair = |m: &fmch_poincare::Multiplier| serde_json::json!([m.re, m.im]);
    let failure = match fp.status {
        NewtonStatus::StepFailed(r) => Some(r.name()),
        _ => None,
    };
    let converged = fp.status == NewtonStatus::Converged;
    serde_json::json!({
        "status": fp.status.name(),
        "failure_reason": failure,
        "formulation": fp.formulation.name(),
        "speed": speed,
        "z": {
            "y_h": fp.z.y_h, "vx": fp.z.vx, "vy": fp.z.vy, "phi": fp.z.phi, "dphi": fp.z.dphi,
        },
        "residual": num(fp.residual),
        "residuals": fp.residuals.iter().map(|&r| num(r)).collect::<Vec<_>>(),
        "iterations": fp.iterations,
        "multipliers": if converged { fp.multipliers.iter().map(pair).collect::<Vec<_>>() } else { vec![] },
        "multiplier_moduli": if converged { fp.multipliers.iter().map(|m| m.abs()).collect::<Vec<_>>() } else { vec![] },
        "trivial_multiplier": fp.trivial_multiplier.as_ref().map(pair),
        "trivial_deviation": fp.trivial_deviation.map(num),
        "trivial_suspect": fp.trivial_suspect,
        "max_nontrivial_multiplier": num(fp.max_nontrivial),
        "stable": fp.stable,
        "step_length": fp.metrics.map(|m| m.step_length),
        "step_time": fp.metrics.map(|m| m.step_time),
        "metrics": fp.metrics,
        "evidence": fp.evidence.map(|e| serde_json::json!({
            "steps_survived": e.steps_survived,
            "failure": e.failure.map(|r| r.name()),
            "speed_drift_per_step": num(e.speed_drift_per_step),
        })),
        "map_evaluations": fp.map_evaluations,
        "rhs_evaluations": fp.rhs_evaluations,
        "wall_time_s": wall,
    })
}

fn text(fp: &FixedPoint, speed: f64) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "fixed point at section speed {speed} m/s ({} formulation)", fp.formulation.name());
    let status = match fp.status {
        NewtonStatus::StepFailed(r) => format!("step_failed ({r})"),
        other => other.name().to_string(),
    };
    let _ = writeln!(s, "  status      {status} after {} Newton iterations", fp.iterations);
    let z = fp.z;
    let _ = writeln!(
        s,
        "  z           y_h = {:.9} m, vx = {:.9} m/s, vy = {:.3e} m/s, phi = {:.9} rad, dphi = {:.9} rad/s",
        z.y_h, z.vx, z.vy, z.phi, z.dphi
    );
    if fp.residual.is_finite() {
        let _ = writeln!(s, "  residual    {:.3e} (max |P(z) - z| over all five components)", fp.residual);
    } else {
        let _ = writeln!(s, "  residual    none: the step from z failed, so P(z) is not defined");
    }
    if fp.status == NewtonStatus::Converged {
        let _ = writeln!(s, "  multipliers");
        for (k, m) in fp.multipliers.iter().enumerate() {
            let tag = if Some(k) == fp.trivial_index { "  (trivial: along the gait family)" } else { "" };
            let _ = writeln!(s, "    {:+.8} {:+.8}i   |lambda| = {:.8}{tag}", m.re, m.im, m.abs());
        }
        let _ = writeln!(
            s,
            "  stability   largest nontrivial |lambda| = {:.6}: {}",
            fp.max_nontrivial,
            if fp.stable { "stable" } else { "unstable" }
        );
        if let Some(m) = fp.metrics {
            let _ = writeln!(
                s,
                "  gait        step length {:.4} m, step time {:.4} s, double support {:.1} %, mean speed {:.4} m/s, trunk {:.4}..{:.4} rad",
                m.step_length,
                m.step_time,
                100.0 * m.ds_fraction,
                m.mean_speed,
                m.phi_min,
                m.phi_max
            );
        }
    } else if let Some(e) = fp.evidence {
        let _ = writeln!(
            s,
            "  no gait     a walk from the seed survived {} steps{}; speed drift {}",
            e.steps_survived,
            e.failure.map(|r| format!(" and ended: {r}")).unwrap_or_default(),
            drift_text(e.speed_drift_per_step)
        );
    }
    let _ = writeln!(
        s,
        "  work        {} map evaluations, {} right-hand-side evaluations (this solve)",
        fp.map_evaluations, fp.rhs_evaluations
    );
    s
}
