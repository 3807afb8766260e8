//! `fmch sweep`: run (or resume) a parameter sweep from a TOML spec and
//! write one row per point to Parquet part files under
//! `<out>/<sweep name>/`. The spec format and the output columns are
//! documented in `docs/sweep.md` and the README; the engine is the `fmch-sweep` crate.

use crate::error::user;
use clap::Args;
use fmch_sweep::{Plan, Progress, RunOptions, Shard, Spec, SweepError};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;

/// Arguments of `fmch sweep`.
#[derive(Debug, Clone, Args)]
pub struct SweepArgs {
    /// The sweep spec (TOML), e.g. sweeps/paper-table2.toml
    pub spec: PathBuf,
    /// Base folder of the results; they go to <OUT>/<sweep name>/
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Worker threads (default: one per core)
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
    /// Run only the I-th of N disjoint parts (part % N == I), e.g. for SLURM
    /// array jobs writing into one folder
    #[arg(long, value_name = "I/N", value_parser = parse_shard)]
    pub shard: Option<Shard>,
    /// Delete earlier results in the sweep's folder and start over (needed
    /// when the spec changed)
    #[arg(long)]
    pub fresh: bool,
    /// Validate the spec, print the plan and exit without computing
    #[arg(long)]
    pub dry_run: bool,
}

fn parse_shard(s: &str) -> Result<Shard, String> {
    s.parse::<Shard>().map_err(|e| e.to_string())
}

/// An indicatif bar on stderr, hidden when stderr is not a terminal.
struct Bar(ProgressBar);

impl Progress for Bar {
    fn start(&self, total: u64, done: u64) {
        self.0.set_length(total);
        self.0.set_position(done);
        self.0.reset_eta();
    }
    fn advance(&self, n: u64) {
        self.0.inc(n);
    }
    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

fn bar() -> Bar {
    let pb = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr());
    if !std::io::stderr().is_terminal() {
        pb.set_draw_target(ProgressDrawTarget::hidden());
    }
    if let Ok(style) =
        ProgressStyle::with_template("{bar:40} {pos}/{len} points  {per_sec}  elapsed {elapsed}  ETA {eta}")
    {
        pb.set_style(style);
    }
    Bar(pb)
}

/// Errors the user can fix exit with 2, the others with 1.
fn classify(e: SweepError) -> anyhow::Error {
    match e {
        SweepError::Spec(_) | SweepError::SpecChanged { .. } | SweepError::BadOption { .. } => user(e.to_string()),
        SweepError::Io { action: "create the output folder", .. } => user(e.to_string()),
        other => anyhow::Error::new(other),
    }
}

/// Runs `fmch sweep`.
pub fn run(args: SweepArgs) -> anyhow::Result<()> {
    let spec = Spec::from_file(&args.spec).map_err(|e| classify(e.into()))?;
    if args.threads == Some(0) {
        return Err(user("--threads: expected an integer >= 1, found `0`"));
    }
    let shard = args.shard.unwrap_or_default();
    if args.dry_run {
        let plan = Plan::new(&spec);
        let axes: Vec<String> = spec.axes.iter().map(|a| format!("{} ({})", a.name, a.values.len())).collect();
        let hips: Vec<&str> = spec.hips.iter().map(|h| h.name()).collect();
        let mine = (0..plan.n_parts()).filter(|p| shard.owns(*p)).count();
        println!(
            "{}: analysis {}, hips [{}], axes [{}]{}; {} points in {} chunks and {} parts ({} in shard {}); spec hash {}",
            spec.name,
            spec.analysis.name(),
            hips.join(", "),
            axes.join(", "),
            spec.sample.as_ref().map_or(String::new(), |s| format!(", {} sample points ({})", s.n, s.method.name())),
            plan.n_points(),
            plan.n_chunks(),
            plan.n_parts(),
            mine,
            shard,
            spec.hash_hex(),
        );
        return Ok(());
    }
    let opts = RunOptions { out: args.out, threads: args.threads, shard, fresh: args.fresh };
    let progress = bar();
    let summary = fmch_sweep::run(&spec, &opts, &progress).map_err(classify)?;
    println!("{summary}");
    Ok(())
}
