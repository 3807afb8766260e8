//! The driver: resume logic, rayon over parts, atomic part files, the
//! manifest and the summary.

use crate::analysis::{self, Counts};
use crate::error::SweepError;
use crate::output::{self, Manifest, OwnFile, PartRecord, SPEC_COPY, Shard, TOOL_VERSION};
use crate::plan::Plan;
use crate::spec::{Analysis, Spec};
use crate::table::TableBuilder;
use arrow_array::RecordBatch;
use parquet::file::metadata::KeyValue;
use rayon::prelude::*;
use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// How to run a sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOptions {
    /// Base folder; results go to `<out>/<spec name>`.
    pub out: PathBuf,
    /// Worker threads (a local rayon pool); `None` uses rayon's global pool.
    pub threads: Option<usize>,
    /// Which shard to run.
    pub shard: Shard,
    /// Delete earlier results in the folder first.
    pub fresh: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self { out: PathBuf::from("results"), threads: None, shard: Shard::default(), fresh: false }
    }
}

/// Receives progress; called from worker threads.
pub trait Progress: Sync {
    /// The run starts: `total` points in this shard, `done` of them already
    /// finished by earlier runs.
    fn start(&self, _total: u64, _done: u64) {}
    /// `n` more points are done.
    fn advance(&self, _n: u64) {}
    /// A stage that does not advance the point count begins (e.g. the
    /// flood fill); `what` says which.
    fn stage(&self, _what: &str) {}
    /// The run ends (successfully or not).
    fn finish(&self) {}
}

/// A [`Progress`] that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;
impl Progress for NoProgress {}

/// What a run did.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Sweep name.
    pub sweep: String,
    /// Analysis name.
    pub analysis: &'static str,
    /// The result folder.
    pub folder: PathBuf,
    /// The shard run.
    pub shard: Shard,
    /// Points of this shard, with their tallies (resumed parts included).
    pub counts: Counts,
    /// Points computed by this run.
    pub computed: u64,
    /// Points found finished from earlier runs.
    pub resumed: u64,
    /// Part files written by this run.
    pub parts_written: u64,
    /// Wall time of this run.
    pub wall: Duration,
    /// The flood fill (unsharded `fixed-points` sweeps).
    pub flood: Option<crate::flood::FloodStats>,
    /// True when the spec asks for the flood fill but this run could not do
    /// it: a shard (`--shard I/N`) sees only its own parts. Once every
    /// shard is done, one unsharded run of the same spec into the same
    /// folder finds every part done and runs the fill over their union
    /// (the files are then those of a single unsharded run).
    pub flood_pending: bool,
    /// Part files a manifest listed whose bytes no longer matched its
    /// record (truncated, emptied, replaced): recomputed by this run.
    pub damaged: Vec<String>,
}

impl std::fmt::Display for Summary {
    /// One line: points, stable, failed by reason, wall time.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let c = &self.counts;
        write!(f, "{}", self.sweep)?;
        if self.shard.count > 1 {
            write!(f, " (shard {})", self.shard)?;
        }
        write!(f, ": {} points ({} computed, {} resumed); ", c.points, self.computed, self.resumed)?;
        match self.analysis {
            "fixed-points" => {
                write!(f, "{} converged, {} stable", c.ok, c.stable)?;
                if c.several_gaits > 0 {
                    write!(f, ", {} with several gaits", c.several_gaits)?;
                }
            }
            "basin" => {
                write!(f, "{} mapped ({} around a stable gait), {} cells", c.ok, c.stable, c.cells)?;
                let secs = self.wall.as_secs_f64();
                if self.computed > 0 && secs > 0.0 {
                    write!(f, " ({:.0} cells/s)", c.cells as f64 / secs)?;
                }
            }
            _ => write!(f, "{} survived", c.ok)?,
        }
        let failed: u64 = c.failed.values().sum();
        write!(f, "; {failed} failed")?;
        if failed > 0 {
            let mut v: Vec<(&String, &u64)> = c.failed.iter().collect();
            v.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
            let parts: Vec<String> = v.iter().map(|(k, n)| format!("{k} {n}")).collect();
            write!(f, " ({})", parts.join(", "))?;
        }
        if let Some(fl) = &self.flood {
            write!(f, "; flood fill {} passes, {} retries, {} points gained a gait", fl.passes, fl.retried, fl.gained)?;
        }
        if !self.damaged.is_empty() {
            write!(f, "; {} damaged part files recomputed ({})", self.damaged.len(), self.damaged.join(", "))?;
        }
        if self.flood_pending {
            write!(
                f,
                "; flood fill not run (a shard sees only its parts): when every shard is done, run the same command once without --shard"
            )?;
        }
        write!(f, "; wall {:.1} s; {}", self.wall.as_secs_f64(), self.folder.display())
    }
}

fn kv(k: &str, v: impl Into<String>) -> KeyValue {
    KeyValue::new(k.to_string(), v.into())
}

/// The key-value metadata of a part file.
fn part_metadata(plan: &Plan<'_>, p: u64) -> Vec<KeyValue> {
    let s = plan.spec();
    let chunks = plan.part_chunks(p);
    let first = plan.chunk_points(chunks.start).start;
    vec![
        kv("fmch.sweep", s.name.clone()),
        kv("fmch.analysis", s.analysis.name()),
        kv("fmch.spec", s.text.clone()),
        kv("fmch.spec_hash", s.hash_hex()),
        kv("fmch.tool_version", TOOL_VERSION),
        kv("fmch.part", p.to_string()),
        kv("fmch.chunks", format!("{}-{}", chunks.start, chunks.end.saturating_sub(1))),
        kv("fmch.points", format!("{}-{}", first, first + plan.part_len(p).saturating_sub(1))),
        kv("fmch.n_points", plan.n_points().to_string()),
    ]
}

/// Computes part `p` and writes its file; returns its record.
fn run_part(plan: &Plan<'_>, dir: &Path, p: u64, progress: &dyn Progress) -> Result<PartRecord, SweepError> {
    let spec = plan.spec();
    // The chunks of a part are computed in parallel too (a part is larger
    // than a chunk, and parts differ in cost), then written in chunk order:
    // the bytes do not depend on which thread finished first.
    let chunks: Vec<u64> = plan.part_chunks(p).collect();
    let results: Vec<Result<(RecordBatch, Counts), SweepError>> = chunks
        .par_iter()
        .with_max_len(1) // a task per chunk: see `run`
        .map(|&c| {
            let mut table = TableBuilder::new(analysis::columns(&spec.analysis));
            let mut counts = Counts::default();
            analysis::run_chunk(plan, c, &mut table, &mut counts, &|| progress.advance(1));
            Ok((table.finish()?, counts))
        })
        .collect();
    let mut counts = Counts::default();
    let mut batches = Vec::with_capacity(results.len());
    for r in results {
        let (batch, c) = r?;
        counts.add(&c);
        batches.push(batch);
    }
    let file = plan.part_file_name(p);
    output::write_part_atomic(dir, &file, &batches, part_metadata(plan, p))?;
    let rows = batches.iter().map(|b| b.num_rows() as u64).sum();
    PartRecord::of_file(dir, p, file, counts, rows)
}

/// Checks the folder against the spec (without writing anything) and
/// returns the parts already done and the folder's file names.
fn read_folder(plan: &Plan<'_>, dir: &Path) -> Result<Folder, SweepError> {
    let spec = plan.spec();
    let names = output::list(dir)?;
    let changed = |what, found: String, expected: String| SweepError::SpecChanged {
        folder: dir.to_path_buf(),
        what,
        found,
        expected,
    };
    // The spec copy decides; manifests must agree with it.
    let copy = dir.join(SPEC_COPY);
    let has_copy = names.iter().any(|n| n == SPEC_COPY);
    if has_copy {
        let text = std::fs::read_to_string(&copy).map_err(|source| SweepError::Io {
            action: "read",
            path: copy.clone(),
            source,
        })?;
        let old = Spec::parse(&copy, &text).map(|s| s.hash_hex()).unwrap_or_else(|_| "an unreadable _spec.toml".into());
        if old != spec.hash_hex() {
            return Err(changed("spec", format!("spec hash {old}"), format!("spec hash {}", spec.hash_hex())));
        }
    }
    let mut done = BTreeMap::new();
    let mut listed: BTreeMap<u64, Vec<PartRecord>> = BTreeMap::new();
    // A record of one of the plan's parts whose file is in the folder.
    let mut list = |r: PartRecord| {
        if r.part < plan.n_parts() && r.file == plan.part_file_name(r.part) && names.contains(&r.file) {
            listed.entry(r.part).or_default().push(r);
        }
    };
    let mut manifests = 0;
    for name in names.iter().filter(|n| output::classify(n) == Some(OwnFile::Manifest)) {
        let m = Manifest::read(&dir.join(name))?;
        manifests += 1;
        if m.spec_hash != spec.hash_hex() {
            return Err(changed(
                "spec",
                format!("spec hash {}", m.spec_hash),
                format!("spec hash {}", spec.hash_hex()),
            ));
        }
        if m.format != output::MANIFEST_FORMAT {
            return Err(changed(
                "table format",
                format!("format {}", m.format),
                format!("format {}", output::MANIFEST_FORMAT),
            ));
        }
        if m.tool_version != TOOL_VERSION {
            return Err(changed("tool version", m.tool_version.clone(), TOOL_VERSION.to_string()));
        }
        m.parts.into_iter().for_each(&mut list);
    }
    // The journals: parts a shard finished after its manifest was written
    // (the manifest, written first, was checked above).
    for name in names.iter().filter(|n| output::classify(n) == Some(OwnFile::Journal)) {
        manifests += 1;
        output::read_journal(&dir.join(name))?.into_iter().for_each(&mut list);
    }
    // A part is done when a record of it (any manifest's) matches its file
    // byte for byte; a truncated, emptied or replaced file is recomputed.
    let mut damaged = Vec::new();
    for (part, records) in listed {
        match records.into_iter().find(|r| r.matches_file(dir)) {
            Some(r) => {
                done.insert(part, r);
            }
            None => damaged.push(plan.part_file_name(part)),
        }
    }
    let has_parts = names.iter().any(|n| output::classify(n) == Some(OwnFile::Part));
    if !has_copy && (has_parts || manifests > 0) {
        return Err(changed("spec", "results without _spec.toml".into(), format!("spec hash {}", spec.hash_hex())));
    }
    Ok(Folder { done, names, damaged })
}

/// What [`read_folder`] found.
struct Folder {
    /// The parts done (their file matches a manifest's record).
    done: BTreeMap<u64, PartRecord>,
    /// The folder's file names.
    names: Vec<String>,
    /// Part files listed in a manifest that no longer match the record.
    damaged: Vec<String>,
}

/// Checks the folder against the spec and returns the parts already done.
/// The caller holds the folder locks ([`output::lock_folder`]).
fn prepare(
    plan: &Plan<'_>,
    dir: &Path,
    opts: &RunOptions,
) -> Result<(BTreeMap<u64, PartRecord>, Vec<String>), SweepError> {
    let spec = plan.spec();
    let shard = opts.shard;
    let remove = |name: &str| remove_if_there(&dir.join(name));
    if opts.fresh {
        if shard.count == 1 {
            output::clear(dir)?;
        } else {
            // Only this shard's parts and manifest (and the points file,
            // which summarised them); the other shards' work stays.
            for p in (0..plan.n_parts()).filter(|p| shard.owns(*p)) {
                remove(&plan.part_file_name(p))?;
            }
            remove(&shard.manifest_name())?;
            remove(&shard.journal_name())?;
            remove(crate::points::POINTS_FILE)?;
            remove(crate::basin::BASINS_FILE)?;
        }
    }
    // The spec copy is written once (by whichever run comes first) and then
    // checked like any existing one.
    if !dir.join(SPEC_COPY).exists() && !output::list(dir)?.iter().any(|n| output::classify(n) == Some(OwnFile::Part)) {
        output::write_bytes_once(dir, SPEC_COPY, spec.text.as_bytes())?;
    }
    let Folder { done, names, damaged } = read_folder(plan, dir)?;
    // Leftover temporary files: of this shard's parts and manifest (this run
    // holds the shard's lock, so nobody is writing them), and of the shared
    // files when the process that wrote them is gone.
    let mut own: HashSet<String> =
        (0..plan.n_parts()).filter(|p| shard.owns(*p)).map(|p| plan.part_file_name(p)).collect();
    own.insert(shard.manifest_name());
    for name in &names {
        let Some((file, pid)) = output::temp_owner(name) else { continue };
        if output::classify(file).is_none() {
            continue;
        }
        let gone = pid.is_none_or(|p| p != std::process::id() && !output::process_alive(p));
        if own.contains(file) || gone {
            remove(name)?;
        }
    }
    if !names.iter().any(|n| n == output::SCHEMA_FILE) {
        let schema = crate::table::schema_document(&spec.analysis);
        output::write_bytes_once(dir, output::SCHEMA_FILE, schema.as_bytes())?;
    }
    Ok((done, damaged))
}

/// What `fmch sweep --dry-run` reports about a shard: how much is done and
/// a rough time estimate. Nothing is written.
#[derive(Debug, Clone, PartialEq)]
pub struct DryRun {
    /// Points of this shard.
    pub points: u64,
    /// Parts of this shard.
    pub parts: u64,
    /// Of them, finished by earlier runs (listed in a manifest, file present).
    pub done_parts: u64,
    /// Points in those parts.
    pub done_points: u64,
    /// Why the folder cannot be resumed with this spec (it holds another
    /// spec, tool version or table format; the run would refuse it unless
    /// `--fresh`), else `None`.
    pub refused: Option<String>,
    /// Points computed (and thrown away) to time the analysis.
    pub sampled_points: u64,
    /// Their wall time on one thread, s.
    pub sampled_seconds: f64,
    /// Threads the estimate assumes.
    pub threads: usize,
}

impl DryRun {
    /// Estimated wall time of the remaining points, s: the sampled cost per
    /// point times the points left, over the threads (the flood fill not
    /// included). `None` when nothing was sampled.
    pub fn estimate_seconds(&self) -> Option<f64> {
        let left = self.points - if self.refused.is_some() { 0 } else { self.done_points };
        (self.sampled_points > 0)
            .then(|| self.sampled_seconds / self.sampled_points as f64 * left as f64 / self.threads.max(1) as f64)
    }
}

/// The most worker threads a run may ask for.
pub const MAX_THREADS: usize = 1024;

fn check_threads(threads: Option<usize>) -> Result<(), SweepError> {
    match threads {
        Some(n) if n == 0 || n > MAX_THREADS => Err(SweepError::BadOption {
            option: "--threads",
            expected: "an integer in [1, 1024]",
            found: n.to_string(),
        }),
        _ => Ok(()),
    }
}

/// `--dry-run`: reads the folder (if any) without writing, and times the
/// analysis on up to 8 chunks spread evenly over the shard's remaining parts
/// (at most about `budget` of computing, one thread), to estimate the run.
pub fn dry_run(spec: &Spec, opts: &RunOptions, budget: Duration) -> Result<DryRun, SweepError> {
    check_threads(opts.threads)?;
    let plan = Plan::new(spec);
    let dir = opts.out.join(&spec.name);
    let mine: Vec<u64> = (0..plan.n_parts()).filter(|p| opts.shard.owns(*p)).collect();
    let (done, refused) = if dir.is_dir() && !opts.fresh {
        match read_folder(&plan, &dir) {
            Ok(f) => (f.done, None),
            Err(e @ SweepError::SpecChanged { .. }) => (BTreeMap::new(), Some(e.to_string())),
            Err(e) => return Err(e),
        }
    } else {
        (BTreeMap::new(), None)
    };
    let done_parts: Vec<u64> = mine.iter().copied().filter(|p| done.contains_key(p)).collect();
    let todo: Vec<u64> = mine.iter().copied().filter(|p| !done.contains_key(p)).collect();
    let chunks: Vec<u64> = todo.iter().flat_map(|&p| plan.part_chunks(p)).collect();
    let n_sample = chunks.len().min(8);
    let started = Instant::now();
    let mut sampled = 0;
    for k in 0..n_sample {
        if k > 0 && started.elapsed() > budget {
            break;
        }
        let c = chunks[k * chunks.len() / n_sample];
        let mut table = TableBuilder::new(analysis::columns(&spec.analysis));
        let mut counts = Counts::default();
        analysis::run_chunk(&plan, c, &mut table, &mut counts, &|| {});
        sampled += counts.points;
    }
    Ok(DryRun {
        points: mine.iter().map(|&p| plan.part_len(p)).sum(),
        parts: mine.len() as u64,
        done_parts: done_parts.len() as u64,
        done_points: done_parts.iter().map(|&p| plan.part_len(p)).sum(),
        refused,
        sampled_points: sampled,
        sampled_seconds: started.elapsed().as_secs_f64(),
        threads: opts.threads.unwrap_or_else(rayon::current_num_threads),
    })
}

/// A run on a folder it cannot write: the summary of the finished shard
/// (nothing computed, nothing written), or an error saying what is missing.
fn complete_read_only(plan: &Plan<'_>, dir: &Path, opts: &RunOptions, started: Instant) -> Result<Summary, SweepError> {
    let spec = plan.spec();
    let shard = opts.shard;
    let done = read_folder(plan, dir)?.done;
    let mine: Vec<u64> = (0..plan.n_parts()).filter(|p| shard.owns(*p)).collect();
    let missing = mine.iter().filter(|p| !done.contains_key(p)).count();
    let flood = Manifest::read(&dir.join(shard.manifest_name())).ok().and_then(|m| m.flood);
    let wants_fill = shard.count == 1 && spec.analysis.wants_flood();
    let points_missing = shard.count == 1 && summary_file(&spec.analysis).is_some_and(|f| !dir.join(f).exists());
    if missing > 0 || (wants_fill && flood.is_none()) || points_missing {
        let what = if missing > 0 {
            format!("{missing} of its {} parts are not done", mine.len())
        } else {
            "its flood fill or points file is not done".to_string()
        };
        return Err(SweepError::Io {
            action: "write into (it is read-only, and the sweep is not complete:",
            path: dir.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::PermissionDenied, format!("{what})")),
        });
    }
    let mut counts = Counts::default();
    for p in &mine {
        counts.add(&done[p].counts);
    }
    Ok(Summary {
        sweep: spec.name.clone(),
        analysis: spec.analysis.name(),
        folder: dir.to_path_buf(),
        shard,
        computed: 0,
        resumed: counts.points,
        counts,
        parts_written: 0,
        flood,
        flood_pending: shard.count > 1 && spec.analysis.wants_flood(),
        damaged: vec![],
        wall: started.elapsed(),
    })
}

/// The per-point summary file an unsharded, complete run writes:
/// `_points.parquet` (fixed-points) or `_basins.parquet` (basin).
fn summary_file(a: &Analysis) -> Option<&'static str> {
    match a {
        Analysis::FixedPoints { .. } => Some(crate::points::POINTS_FILE),
        Analysis::Basin { .. } => Some(crate::basin::BASINS_FILE),
        Analysis::Survival { .. } => None,
    }
}

/// How often a running shard's journal is synced to the disk, at most.
/// Each part's record is appended to the journal (`_manifest.jsonl`) as
/// the part finishes, so a killed run loses none; a power cut may lose the
/// last second's, whose parts the next run computes again, to the same
/// bytes. The manifest itself is rewritten whole (about 390 bytes a part),
/// so rewriting it after every part cost the square of the number of
/// parts (3.6 s over the 2066 parts of `sweeps/stable-region.toml`, about
/// 4 hours over a night's 130,000); it is now written when a run starts,
/// ends or fails, with the journal's records, and the journal removed.
const JOURNAL_SYNC: Duration = Duration::from_secs(1);

/// The manifest of a running shard and its journal ([`JOURNAL_SYNC`]).
struct Record<'a> {
    manifest: Manifest,
    dir: &'a Path,
    name: &'a str,
    /// The journal's file name ([`Shard::journal_name`]).
    journal_name: String,
    /// The journal, open for appending once a part is added.
    journal: Option<std::fs::File>,
    /// Whether a part was added since the manifest was written.
    dirty: bool,
    synced: Instant,
}

impl<'a> Record<'a> {
    /// The manifest as just written to `dir/name`. The journal beside it,
    /// left by an earlier run whose records the manifest now holds, is
    /// removed.
    fn new(manifest: Manifest, dir: &'a Path, name: &'a str, journal_name: String) -> Result<Self, SweepError> {
        remove_if_there(&dir.join(&journal_name))?;
        Ok(Record { manifest, dir, name, journal_name, journal: None, dirty: false, synced: Instant::now() })
    }
    /// Adds a finished part's record: appended to the journal at once (one
    /// line; synced at most every [`JOURNAL_SYNC`]), and to the manifest's
    /// list, in part order, for its next write.
    fn add(&mut self, rec: PartRecord) -> Result<(), SweepError> {
        use std::io::Write as _;
        let path = self.dir.join(&self.journal_name);
        let err = |source| SweepError::Io { action: "append to", path: path.clone(), source };
        let mut line = serde_json::to_string(&rec).map_err(|e| SweepError::Internal(e.to_string()))?;
        line.push('\n');
        let mut f = match self.journal.take() {
            Some(f) => f,
            None => std::fs::OpenOptions::new().create(true).append(true).open(&path).map_err(err)?,
        };
        f.write_all(line.as_bytes()).map_err(err)?;
        if self.synced.elapsed() >= JOURNAL_SYNC {
            f.sync_data().map_err(err)?;
            self.synced = Instant::now();
        }
        self.journal = Some(f);
        let at = self.manifest.parts.partition_point(|r| r.part < rec.part);
        self.manifest.parts.insert(at, rec);
        self.dirty = true;
        Ok(())
    }
    /// Writes the manifest, if a part was added since it was last written,
    /// and then removes the journal (the manifest holds its records).
    fn flush(&mut self) -> Result<(), SweepError> {
        if !self.dirty {
            return Ok(());
        }
        self.manifest.write(self.dir, self.name)?;
        self.journal = None;
        remove_if_there(&self.dir.join(&self.journal_name))?;
        self.dirty = false;
        Ok(())
    }
}

/// Removes a file; one already gone is fine.
fn remove_if_there(path: &Path) -> Result<(), SweepError> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(SweepError::Io { action: "remove", path: path.to_path_buf(), source: e })
        }
        _ => Ok(()),
    }
}

/// Runs (or resumes) a sweep.
pub fn run(spec: &Spec, opts: &RunOptions, progress: &dyn Progress) -> Result<Summary, SweepError> {
    let started = Instant::now();
    check_threads(opts.threads)?;
    let plan = Plan::new(spec);
    let dir = opts.out.join(&spec.name);
    std::fs::create_dir_all(&dir).map_err(|source| SweepError::Io {
        action: "create the output folder",
        path: dir.clone(),
        source,
    })?;
    let _locks = match output::lock_folder(&dir, opts.shard) {
        Ok(l) => l,
        // A folder this user cannot write: fine when it is complete.
        Err(SweepError::Io { source, .. })
            if !opts.fresh
                && matches!(
                    source.kind(),
                    std::io::ErrorKind::PermissionDenied | std::io::ErrorKind::ReadOnlyFilesystem
                ) =>
        {
            return complete_read_only(&plan, &dir, opts, started);
        }
        Err(e) => return Err(e),
    };
    let (done, damaged) = prepare(&plan, &dir, opts)?;

    let shard = opts.shard;
    let mine: Vec<u64> = (0..plan.n_parts()).filter(|p| shard.owns(*p)).collect();
    let manifest = Manifest {
        format: output::MANIFEST_FORMAT,
        sweep: spec.name.clone(),
        spec_hash: spec.hash_hex(),
        tool_version: TOOL_VERSION.to_string(),
        analysis: spec.analysis.name().to_string(),
        shard_index: shard.index,
        shard_count: shard.count,
        n_parts: plan.n_parts(),
        n_points: plan.n_points(),
        parts: mine.iter().filter_map(|p| done.get(p).cloned()).collect(),
        flood: None,
    };
    let todo: Vec<u64> = mine.iter().copied().filter(|p| !done.contains_key(p)).collect();
    let mut manifest = manifest;
    if todo.is_empty() {
        // A finished sweep keeps the record of its flood fill.
        let path = dir.join(shard.manifest_name());
        if let Ok(old) = Manifest::read(&path) {
            manifest.flood = old.flood;
        }
    }
    let total: u64 = mine.iter().map(|p| plan.part_len(*p)).sum();
    let resumed: u64 = manifest.parts.iter().map(|r| r.counts.points).sum();
    let manifest_name = shard.manifest_name();
    manifest.write(&dir, &manifest_name)?;

    progress.start(total, resumed);
    let manifest = Mutex::new(Record::new(manifest, &dir, &manifest_name, shard.journal_name())?);
    // A task per part and per chunk (`with_max_len(1)`, here and in
    // `run_part`). Rayon's default splits a range into a few contiguous
    // pieces, each run in turn by one thread, so near the end of a part the
    // other thread found nothing to steal while the part was written and the
    // rest of its piece waited behind it: the second of 2 threads was idle
    // 0.13 s of a 1.14 s first pass on the sweep bench's box (timeline of
    // the chunks). A task per chunk costs well under a microsecond against
    // milliseconds of work.
    let lock = || manifest.lock().map_err(|_| SweepError::Internal("manifest lock poisoned".into()));
    let work = || {
        let parts = todo.par_iter().with_max_len(1).try_for_each(|&p| -> Result<(), SweepError> {
            let rec = run_part(&plan, &dir, p, progress)?;
            lock()?.add(rec)
        });
        // What was recorded before a failure goes into the manifest too.
        let flushed = lock()?.flush();
        parts?;
        flushed?;
        let mut record = lock()?;
        let m = &mut record.manifest;
        // The flood fill needs every part: unsharded runs only.
        let complete = m.parts.len() as u64 == plan.n_parts();
        let mut filled = false;
        if shard.count == 1 && m.flood.is_none() && complete {
            if spec.analysis.wants_flood() {
                progress.stage("flood fill: retrying points without a gait from their grid neighbours' gaits");
            }
            let meta = |p: u64| part_metadata(&plan, p);
            if crate::flood::flood_fill(&plan, &dir, m, &meta)?.is_some() {
                m.write(&dir, &manifest_name)?;
                filled = true;
            }
        }
        // The per-point summary, from every part (after the fill); a shard
        // that changed parts removes one that no longer matches them.
        if let Some(file) = summary_file(&spec.analysis) {
            let points = dir.join(file);
            if shard.count == 1 && complete && (filled || !todo.is_empty() || !points.exists()) {
                let mut kv = part_metadata(&plan, 0);
                kv.retain(|k| !matches!(k.key.as_str(), "fmch.part" | "fmch.chunks" | "fmch.points"));
                kv.push(KeyValue::new(
                    "fmch.table".to_string(),
                    file.trim_start_matches('_').trim_end_matches(".parquet").to_string(),
                ));
                match &spec.analysis {
                    Analysis::Basin { basin, .. } => crate::basin::write_summary(&plan, basin, &dir, m, kv)?,
                    _ => crate::points::write_points(&plan, &dir, m, kv)?,
                }
            } else if shard.count > 1 && !todo.is_empty() && points.exists() {
                std::fs::remove_file(&points).map_err(|source| SweepError::Io {
                    action: "remove the stale",
                    path: points.clone(),
                    source,
                })?;
            }
        }
        Ok::<(), SweepError>(())
    };
    let result = match opts.threads {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| SweepError::ThreadPool { threads: n, message: e.to_string() })?
            .install(work),
        None => work(),
    };
    progress.finish();
    result?;

    let manifest = manifest.into_inner().map_err(|_| SweepError::Internal("manifest lock poisoned".into()))?.manifest;
    let mut counts = Counts::default();
    for r in &manifest.parts {
        counts.add(&r.counts);
    }
    Ok(Summary {
        sweep: spec.name.clone(),
        analysis: spec.analysis.name(),
        folder: dir,
        shard,
        computed: counts.points - resumed,
        resumed,
        counts,
        parts_written: todo.len() as u64,
        flood: manifest.flood,
        flood_pending: shard.count > 1 && spec.analysis.wants_flood(),
        damaged: damaged.into_iter().filter(|f| mine.iter().any(|&p| plan.part_file_name(p) == *f)).collect(),
        wall: started.elapsed(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each record goes to the journal at once; the manifest gets them all
    /// on `flush`, in part order, and the journal is removed then (and when
    /// a run starts with a manifest that holds its records).
    #[test]
    fn records_go_to_the_journal_at_once_and_into_the_manifest_on_flush() {
        let dir = std::env::temp_dir().join(format!("fmch-run-record-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let manifest = Manifest {
            format: output::MANIFEST_FORMAT,
            sweep: "s".into(),
            spec_hash: "0".into(),
            tool_version: TOOL_VERSION.into(),
            analysis: "survival".into(),
            shard_index: 0,
            shard_count: 1,
            n_parts: 4,
            n_points: 4,
            parts: vec![],
            flood: None,
        };
        let rec = |part: u64| PartRecord {
            part,
            file: format!("part-{part}.parquet"),
            counts: Counts::default(),
            bytes: 1,
            rows: 1,
            fnv1a64: "0".into(),
        };
        let parts = |v: Vec<PartRecord>| v.iter().map(|r| r.part).collect::<Vec<u64>>();
        let on_disk = || Manifest::read(&dir.join("_manifest.json")).map(|m| parts(m.parts));
        let journal = || parts(output::read_journal(&dir.join("_manifest.jsonl")).unwrap());
        manifest.write(&dir, "_manifest.json").unwrap();
        // A journal left by a run whose records the manifest now holds.
        std::fs::write(dir.join("_manifest.jsonl"), b"stale\n").unwrap();
        let mut r = Record::new(manifest, &dir, "_manifest.json", "_manifest.jsonl".into()).unwrap();
        assert!(!dir.join("_manifest.jsonl").exists());
        r.add(rec(2)).unwrap();
        r.add(rec(0)).unwrap();
        assert_eq!(journal(), vec![2, 0]);
        assert_eq!(on_disk().unwrap(), Vec::<u64>::new());
        // A line cut short by a kill is skipped.
        {
            use std::io::Write as _;
            let mut f = std::fs::OpenOptions::new().append(true).open(dir.join("_manifest.jsonl")).unwrap();
            f.write_all(b"{\"part\":3,\"fi").unwrap();
        }
        assert_eq!(journal(), vec![2, 0]);
        r.flush().unwrap();
        assert_eq!(on_disk().unwrap(), vec![0, 2]);
        assert!(!dir.join("_manifest.jsonl").exists());
        // Nothing new: flush does not write.
        std::fs::remove_file(dir.join("_manifest.json")).unwrap();
        r.flush().unwrap();
        assert!(on_disk().is_err());
        r.add(rec(3)).unwrap();
        assert_eq!(journal(), vec![3]);
        r.flush().unwrap();
        assert_eq!(on_disk().unwrap(), vec![0, 2, 3]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The read-only path (taken when the folder's lock file cannot be
    /// created; not reachable as root, so tested here directly): a complete
    /// folder gives the finished summary without writing, an incomplete one
    /// an error saying what is missing.
    #[test]
    fn a_read_only_folder_is_fine_when_complete() {
        let text = "name = \"ro\"\nanalysis = \"survival\"\nhips = [\"fmch\"]\n\
                    [[axis]]\nname = \"mu\"\nvalues = [0.3, 0.34]\n[survival]\nsteps = 1\n\
                    [layout]\nchunk_size = 1\nchunks_per_part = 1\n";
        let spec = Spec::parse("ro.toml", text).unwrap();
        let out = std::env::temp_dir().join(format!("fmch-run-ro-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let opts = RunOptions { out: out.clone(), threads: Some(1), ..Default::default() };
        let first = run(&spec, &opts, &NoProgress).unwrap();
        let plan = Plan::new(&spec);
        let dir = out.join("ro");
        let before: Vec<(String, Vec<u8>)> = output::list(&dir)
            .unwrap()
            .into_iter()
            .map(|n| (n.clone(), std::fs::read(dir.join(&n)).unwrap()))
            .collect();
        let s = complete_read_only(&plan, &dir, &opts, Instant::now()).unwrap();
        assert_eq!((s.computed, s.resumed, s.counts.clone()), (0, 2, first.counts.clone()));
        let after: Vec<(String, Vec<u8>)> = output::list(&dir)
            .unwrap()
            .into_iter()
            .map(|n| (n.clone(), std::fs::read(dir.join(&n)).unwrap()))
            .collect();
        assert_eq!(before, after, "nothing written");
        std::fs::remove_file(dir.join(plan.part_file_name(1))).unwrap();
        let e = complete_read_only(&plan, &dir, &opts, Instant::now()).unwrap_err().to_string();
        assert!(e.contains("1 of its 2 parts are not done"), "{e}");
        std::fs::remove_dir_all(&out).unwrap();
    }
}
