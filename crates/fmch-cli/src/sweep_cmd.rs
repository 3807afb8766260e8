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
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// `println!` through [`crate::output::print_stdout`]: a closed pipe
/// (`fmch sweep --dry-run | head -1`) ends the output instead of panicking.
macro_rules! outln {
    ($($t:tt)*) => {
        crate::output::print_stdout(&format!("{}\n", format_args!($($t)*)))
    };
}

/// Arguments of `fmch sweep`.
#[derive(Debug, Clone, Args)]
// The field docs are the `--help` text, whose brackets (`[default: ...]`,
// `[params]`, units `[s]`) and placeholders (`<RESULTS_DIR>`) are literal
// there, not links or HTML.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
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
    /// Validate the spec, print the plan, what the folder already holds and
    /// a time estimate (from timing a few chunks, not written), and exit
    #[arg(long)]
    pub dry_run: bool,
    /// Do not write the default plots (`_plots/*.png` in the results
    /// folder) when the sweep is complete
    #[arg(long)]
    pub no_plots: bool,
    /// When stderr is not a terminal (SLURM logs, nohup): print a progress
    /// line (points done, rate, ETA) every this many seconds; 0 for none
    #[arg(long, value_name = "S", default_value_t = 60)]
    pub progress_every: u64,
}

fn parse_shard(s: &str) -> Result<Shard, String> {
    s.parse::<Shard>().map_err(|e| e.to_string())
}

/// Progress on stderr: an indicatif bar on a terminal, else (SLURM logs,
/// nohup) a plain line every `every` (points done, rate, ETA), plus a line
/// at the start, at each stage and at the end.
enum Bar {
    Terminal(ProgressBar),
    Log(Log),
}

struct Log {
    name: String,
    every: Option<Duration>,
    state: Mutex<LogState>,
}

struct LogState {
    start: Instant,
    last: Instant,
    total: u64,
    done: u64,
    resumed: u64,
}

impl Log {
    fn line(&self, s: &LogState) -> String {
        let elapsed = s.start.elapsed().as_secs_f64();
        let computed = s.done - s.resumed;
        let rate = computed as f64 / elapsed.max(1e-9);
        let left = s.total.saturating_sub(s.done);
        let eta = if computed > 0 { format!("{:.0} s", left as f64 / rate) } else { "unknown".into() };
        format!(
            "[fmch sweep {}] {}/{} points ({:.1}%), {:.0} points/s, elapsed {:.0} s, ETA {eta}",
            self.name,
            s.done,
            s.total,
            100.0 * s.done as f64 / s.total.max(1) as f64,
            rate,
            elapsed
        )
    }
}

impl Progress for Bar {
    fn start(&self, total: u64, done: u64) {
        match self {
            Bar::Terminal(pb) => {
                pb.set_length(total);
                pb.set_position(done);
                pb.reset_eta();
            }
            Bar::Log(l) => {
                if let Ok(mut s) = l.state.lock() {
                    *s = LogState { start: Instant::now(), last: Instant::now(), total, done, resumed: done };
                }
                if l.every.is_some() {
                    eprintln!("[fmch sweep {}] {total} points, {done} done by earlier runs", l.name);
                }
            }
        }
    }
    fn advance(&self, n: u64) {
        match self {
            Bar::Terminal(pb) => pb.inc(n),
            Bar::Log(l) => {
                let Some(every) = l.every else { return };
                if let Ok(mut s) = l.state.lock() {
                    s.done += n;
                    if s.last.elapsed() >= every {
                        s.last = Instant::now();
                        eprintln!("{}", l.line(&s));
                    }
                }
            }
        }
    }
    fn stage(&self, what: &str) {
        match self {
            Bar::Terminal(pb) => pb.set_message(what.to_string()),
            Bar::Log(l) => {
                if l.every.is_some() {
                    eprintln!("[fmch sweep {}] {what}", l.name);
                }
            }
        }
    }
    fn finish(&self) {
        match self {
            Bar::Terminal(pb) => pb.finish_and_clear(),
            Bar::Log(l) => {
                if let (Some(_), Ok(s)) = (l.every, l.state.lock()) {
                    eprintln!("{}", l.line(&s));
                }
            }
        }
    }
}

fn bar(name: &str, every: u64) -> Bar {
    if !std::io::stderr().is_terminal() {
        let now = Instant::now();
        return Bar::Log(Log {
            name: name.to_string(),
            every: (every > 0).then(|| Duration::from_secs(every)),
            state: Mutex::new(LogState { start: now, last: now, total: 0, done: 0, resumed: 0 }),
        });
    }
    let pb = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr());
    if let Ok(style) =
        ProgressStyle::with_template("{bar:40} {pos}/{len} points  {per_sec}  elapsed {elapsed}  ETA {eta}  {msg}")
    {
        pb.set_style(style);
    }
    Bar::Terminal(pb)
}

/// Errors the user can fix exit with 2, the others with 1.
fn classify(e: SweepError) -> anyhow::Error {
    match e {
        SweepError::Spec(_)
        | SweepError::SpecChanged { .. }
        | SweepError::BadOption { .. }
        | SweepError::Busy { .. } => user(e.to_string()),
        SweepError::Io { action: "create the output folder", .. } => user(e.to_string()),
        other => anyhow::Error::new(other),
    }
}

/// A duration for people: seconds, minutes or hours.
fn human(s: f64) -> String {
    if s < 120.0 {
        format!("{s:.0} s")
    } else if s < 7200.0 {
        format!("{:.0} min", s / 60.0)
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}

/// Runs `fmch sweep`.
pub fn run(args: SweepArgs) -> anyhow::Result<()> {
    let spec = Spec::from_file(&args.spec).map_err(|e| classify(e.into()))?;
    let shard = args.shard.unwrap_or_default();
    let opts = RunOptions { out: args.out, threads: args.threads, shard, fresh: args.fresh };
    if args.dry_run {
        let plan = Plan::new(&spec);
        let axes: Vec<String> = spec.axes.iter().map(|a| format!("{} ({})", a.name, a.values.len())).collect();
        let hips: Vec<&str> = spec.hips.iter().map(|h| h.name()).collect();
        let mine = (0..plan.n_parts()).filter(|p| shard.owns(*p)).count();
        outln!(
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
        let d = fmch_sweep::dry_run(&spec, &opts, Duration::from_secs(3)).map_err(classify)?;
        let folder = opts.out.join(&spec.name);
        match &d.refused {
            Some(why) => outln!("folder {}: {why}", folder.display()),
            None => outln!(
                "folder {}: {} of {} points done ({} of {} parts)",
                folder.display(),
                d.done_points,
                d.points,
                d.done_parts,
                d.parts
            ),
        }
        match d.estimate_seconds() {
            Some(t) => outln!(
                "estimate: {} for the {} points left on {} threads (timed {} points in {:.2} s on one thread; \
                 rough: point costs vary across a grid; the flood fill not included)",
                human(t),
                d.points - if d.refused.is_some() { 0 } else { d.done_points },
                d.threads,
                d.sampled_points,
                d.sampled_seconds
            ),
            None => outln!("estimate: nothing left to compute"),
        }
        return Ok(());
    }
    let progress = bar(&spec.name, args.progress_every);
    let summary = fmch_sweep::run(&spec, &opts, &progress).map_err(classify)?;
    outln!("{summary}");
    if !args.no_plots {
        default_plots(&summary);
    }
    Ok(())
}

/// Writes the default plots of a complete sweep (`fmch plot`'s pictures
/// into `<folder>/_plots/`) and says on stdout which; a shard leaves them to
/// the unsharded run after it. A failure to plot is a warning: the results
/// are written already.
fn default_plots(summary: &fmch_sweep::Summary) {
    if summary.shard.count > 1 {
        outln!("plots: none from a shard (the unsharded run after the shards draws them)");
        return;
    }
    let t0 = Instant::now();
    match crate::plot_cmd::default_plots(&summary.folder) {
        Ok(files) => {
            let names: Vec<String> =
                files.iter().filter_map(|(p, _)| p.file_name()).map(|n| n.to_string_lossy().into_owned()).collect();
            outln!(
                "plots: {} written to {} in {:.2} s: {}",
                names.len(),
                summary.folder.join("_plots").display(),
                t0.elapsed().as_secs_f64(),
                names.join(", ")
            );
        }
        Err(e) => eprintln!("warning: the default plots were not written ({e:#}); the results are complete"),
    }
}
