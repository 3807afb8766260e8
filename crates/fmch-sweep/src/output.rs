//! The result folder: atomic part files, manifests, the spec copy.
//!
//! ```text
//! results/<sweep name>/
//!   _spec.toml                         the spec, as given to the first run
//!   _manifest.json                     finished parts (unsharded runs)
//!   _manifest-shard-<I>-of-<N>.json    finished parts of shard I of N
//!   part-<first chunk>-<last chunk>.parquet
//! ```
//!
//! Every file is written to a hidden temporary file in the same folder
//! (`.<name>.tmp`), fsynced, renamed over the final name and the folder
//! fsynced: a reader (or a resumed run) sees a complete file or none.
//! Temporary files never end in `.parquet`, so `*.parquet` globs skip them;
//! names starting with `_` or `.` are skipped by pyarrow, pandas and polars
//! when they read the folder as a dataset.

use crate::analysis::Counts;
use crate::error::SweepError;
use arrow_array::RecordBatch;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use serde::{Deserialize, Serialize};
use std::fs::{self, File};
use std::path::{Path, PathBuf};

/// The version written to files and checked on resume.
pub const TOOL_VERSION: &str = env!("CARGO_PKG_VERSION");
/// The format of the manifest and of the part tables; checked on resume
/// so that a folder never mixes tables of two formats. 2: the
/// `fixed-points` columns `gait` and `n_gaits`, and `several_gaits` in the
/// manifest. 3: grid values as exact decimals, the `i_<variable>` and
/// `i_sample` index columns, the gait search's columns and `_points.parquet`.
/// 4: the robustness columns `crit_*` and the `basin` analysis.
pub const MANIFEST_FORMAT: u32 = 4;
/// The name of the spec copy.
pub const SPEC_COPY: &str = "_spec.toml";
/// The name of the schema file: every table's columns with type, unit and
/// meaning.
pub const SCHEMA_FILE: &str = "_schema.json";

fn io<'a>(action: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> SweepError + 'a {
    move |source| SweepError::Io { action, path: path.to_path_buf(), source }
}

/// A fresh temporary name for file `name` of `dir`:
/// `.<name>.<pid>-<n>.tmp`, unique per process and write, so that runs
/// writing the same file at once (shards creating `_spec.toml`) never share
/// one; it never matches `*.parquet`.
pub fn temp_path(dir: &Path, name: &str) -> PathBuf {
    static SEQ: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = SEQ.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    dir.join(format!(".{name}.{}-{n}.tmp", std::process::id()))
}

/// The file a temporary name is for, and the process that wrote it (`None`
/// for the older `.<name>.tmp`): `None` when `name` is not a temporary name.
pub fn temp_owner(name: &str) -> Option<(&str, Option<u32>)> {
    let inner = name.strip_prefix('.')?.strip_suffix(".tmp")?;
    if let Some((file, tag)) = inner.rsplit_once('.')
        && let Some((pid, n)) = tag.split_once('-')
        && !pid.is_empty()
        && pid.bytes().all(|b| b.is_ascii_digit())
        && !n.is_empty()
        && n.bytes().all(|b| b.is_ascii_digit())
    {
        return Some((file, pid.parse().ok()));
    }
    Some((inner, None))
}

/// Whether process `pid` may still be running (Linux: `/proc/<pid>`
/// exists; elsewhere assumed alive, so its files are left alone).
pub fn process_alive(pid: u32) -> bool {
    if cfg!(target_os = "linux") { Path::new("/proc").join(pid.to_string()).exists() } else { true }
}

/// The one atomic-write helper of the tool (part files, manifests, the
/// spec copy, and the CLI's tables and plots): `fill` writes the whole
/// content to `tmp` (a path in the same folder as `dest`); then `tmp` is
/// fsynced, renamed over `dest` and the folder fsynced, so that `dest` is
/// either its old content or the complete new one, also after a crash. On
/// any failure `tmp` is removed and `dest` is left as it was. `io` turns an
/// I/O error (action, path, error) into the caller's error type.
pub fn write_file_atomic<E>(
    dest: &Path,
    tmp: &Path,
    fill: impl FnOnce(&Path) -> Result<(), E>,
    io: impl Fn(&'static str, &Path, std::io::Error) -> E,
) -> Result<(), E> {
    let dir = match dest.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let result = (|| {
        // Created here, never opened through an existing name: a file or
        // symlink planted at the temporary name makes the write fail.
        fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(tmp)
            .map_err(|e| io("create the temporary file", tmp, e))?;
        fill(tmp)?;
        File::open(tmp).and_then(|f| f.sync_all()).map_err(|e| io("flush to disk", tmp, e))?;
        fs::rename(tmp, dest).map_err(|e| io("rename the temporary file to", dest, e))?;
        // Makes the rename durable; opening a folder read-only works on Unix.
        #[cfg(unix)]
        File::open(&dir).and_then(|d| d.sync_all()).map_err(|e| io("sync the folder", &dir, e))?;
        Ok(())
    })();
    if result.is_err() {
        let _ = fs::remove_file(tmp);
    }
    result
}

fn sweep_io(action: &'static str, path: &Path, source: std::io::Error) -> SweepError {
    SweepError::Io { action, path: path.to_path_buf(), source }
}

/// Writes bytes atomically to `dir/name`.
pub fn write_bytes_atomic(dir: &Path, name: &str, bytes: &[u8]) -> Result<(), SweepError> {
    let tmp = temp_path(dir, name);
    let fill = |t: &Path| fs::write(t, bytes).map_err(|e| sweep_io("write", t, e));
    write_file_atomic(&dir.join(name), &tmp, fill, sweep_io)
}

/// Writes `dir/name` with `bytes` unless it exists (then it is left as it
/// is, whoever wrote it): a temporary file, fsynced, hard-linked to the
/// name (which fails when the name exists), then removed. Returns whether
/// this call created it. Filesystems without hard links fall back to a
/// rename.
pub fn write_bytes_once(dir: &Path, name: &str, bytes: &[u8]) -> Result<bool, SweepError> {
    let tmp = temp_path(dir, name);
    let dest = dir.join(name);
    let result = (|| {
        let mut f = fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(|e| sweep_io("create the temporary file", &tmp, e))?;
        std::io::Write::write_all(&mut f, bytes).map_err(|e| sweep_io("write", &tmp, e))?;
        f.sync_all().map_err(|e| sweep_io("flush to disk", &tmp, e))?;
        match fs::hard_link(&tmp, &dest) {
            Ok(()) => Ok(true),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(false),
            Err(_) => {
                fs::rename(&tmp, &dest).map(|()| true).map_err(|e| sweep_io("rename the temporary file to", &dest, e))
            }
        }
    })();
    let _ = fs::remove_file(&tmp);
    #[cfg(unix)]
    if result.is_ok() {
        File::open(dir).and_then(|d| d.sync_all()).map_err(|e| sweep_io("sync the folder", dir, e))?;
    }
    result
}

/// The advisory locks a run holds on its folder while it writes (released
/// when dropped, also when the process dies): the folder lock `.lock`,
/// exclusive for an unsharded run and shared for shards, and the shard's
/// own `.lock-shard-I-of-N`, exclusive. So two runs of one shard, or an
/// unsharded run next to shards, never write at once; shards run together.
#[derive(Debug)]
pub struct FolderLock {
    _files: Vec<File>,
}

/// Takes the locks of `shard` on `dir`, or says who holds them.
pub fn lock_folder(dir: &Path, shard: Shard) -> Result<FolderLock, SweepError> {
    let open = |name: &str| {
        let p = dir.join(name);
        fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&p)
            .map_err(|e| sweep_io("open the lock file", &p, e))
    };
    let busy = |holder: String| SweepError::Busy { folder: dir.to_path_buf(), holder };
    let folder = open(".lock")?;
    let taken = if shard.count == 1 { folder.try_lock() } else { folder.try_lock_shared() };
    match taken {
        Ok(()) => {}
        Err(fs::TryLockError::WouldBlock) => {
            return Err(busy(if shard.count == 1 {
                "another run holds it".into()
            } else {
                "an unsharded run holds it".into()
            }));
        }
        Err(fs::TryLockError::Error(e)) => return Err(sweep_io("lock", &dir.join(".lock"), e)),
    }
    let mut files = vec![folder];
    if shard.count > 1 {
        let name = format!(".lock-shard-{}-of-{}", shard.index, shard.count);
        let f = open(&name)?;
        match f.try_lock() {
            Ok(()) => files.push(f),
            Err(fs::TryLockError::WouldBlock) => return Err(busy(format!("shard {shard} is running"))),
            Err(fs::TryLockError::Error(e)) => return Err(sweep_io("lock", &dir.join(name), e)),
        }
    }
    Ok(FolderLock { _files: files })
}

/// Writes record batches as a Parquet file `dir/name`, atomically, with
/// the key-value metadata `kv`.
pub fn write_part_atomic(dir: &Path, name: &str, batches: &[RecordBatch], kv: Vec<KeyValue>) -> Result<(), SweepError> {
    let Some(first) = batches.first() else {
        return Err(SweepError::Internal(format!("part {name} has no rows")));
    };
    write_parquet_atomic(dir, name, first.schema(), kv, batches.iter().cloned().map(Ok))
}

/// Writes the batches an iterator yields, one at a time (memory: one
/// batch), as a Parquet file `dir/name` with schema `schema`, atomically:
/// an error from the iterator or the writer leaves `dir/name` as it was.
pub fn write_parquet_atomic(
    dir: &Path,
    name: &str,
    schema: arrow_schema::SchemaRef,
    kv: Vec<KeyValue>,
    batches: impl Iterator<Item = Result<RecordBatch, SweepError>>,
) -> Result<(), SweepError> {
    let tmp = temp_path(dir, name);
    write_file_atomic(&dir.join(name), &tmp, |t| write_parquet_file(t, schema, kv, batches), sweep_io)
}

/// The one Parquet writer of the tool (sweep parts, `_points.parquet`, the
/// CLI's trajectory and continuation tables): snappy, `created_by` naming
/// the tool version, key-value metadata `kv`, the batches written one at a
/// time to `path` (not atomic by itself: see [`write_file_atomic`]).
pub fn write_parquet_file(
    path: &Path,
    schema: arrow_schema::SchemaRef,
    kv: Vec<KeyValue>,
    batches: impl Iterator<Item = Result<RecordBatch, SweepError>>,
) -> Result<(), SweepError> {
    let mut w = ParquetStream::create(path, schema, kv)?;
    for batch in batches {
        w.write(&batch?)?;
    }
    w.finish(vec![])
}

/// The tool's one Parquet writer (snappy, `created_by` naming the tool),
/// streaming: batches are written as they come, each flushed as a row
/// group once it holds [`ParquetStream::ROW_GROUP_ROWS`] rows, so memory is
/// bounded by a row group; key-value metadata known only at the end (a
/// walk's outcome) is added by [`ParquetStream::finish`]. Writes `path`
/// directly: callers write a temporary file and rename it
/// ([`write_file_atomic`]).
pub struct ParquetStream {
    path: PathBuf,
    w: ArrowWriter<File>,
    rows: u64,
}

impl ParquetStream {
    /// Rows per row group.
    pub const ROW_GROUP_ROWS: usize = 1 << 16;

    /// Creates (truncates) `path` with the metadata `kv`.
    pub fn create(path: &Path, schema: arrow_schema::SchemaRef, kv: Vec<KeyValue>) -> Result<Self, SweepError> {
        let f = File::create(path).map_err(|e| sweep_io("create the temporary file", path, e))?;
        let props = WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .set_created_by(format!("fmch {TOOL_VERSION} (parquet-rs)"))
            .set_key_value_metadata(Some(kv))
            .set_max_row_group_row_count(Some(Self::ROW_GROUP_ROWS))
            .build();
        let w = ArrowWriter::try_new(f, schema, Some(props)).map_err(|e| Self::err(path, e))?;
        Ok(Self { path: path.to_path_buf(), w, rows: 0 })
    }

    fn err(path: &Path, e: parquet::errors::ParquetError) -> SweepError {
        SweepError::Parquet { path: path.to_path_buf(), message: e.to_string() }
    }

    /// Appends a batch.
    pub fn write(&mut self, batch: &RecordBatch) -> Result<(), SweepError> {
        self.rows += batch.num_rows() as u64;
        self.w.write(batch).map_err(|e| Self::err(&self.path, e))
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Bytes written to the file so far (flushed row groups).
    pub fn bytes_written(&self) -> usize {
        self.w.bytes_written()
    }

    /// Adds `kv` to the metadata and writes the footer.
    pub fn finish(mut self, kv: Vec<KeyValue>) -> Result<(), SweepError> {
        for k in kv {
            self.w.append_key_value_metadata(k);
        }
        self.w.close().map_err(|e| Self::err(&self.path, e))?;
        Ok(())
    }
}

/// Column `name` of a part file's batch as Arrow array type `T`, or an
/// internal error naming it (the flood fill and the points file read
/// parts back).
pub(crate) fn column<'a, T: 'static>(b: &'a RecordBatch, name: &str) -> Result<&'a T, SweepError> {
    b.column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<T>())
        .ok_or_else(|| SweepError::Internal(format!("part file lacks column `{name}`")))
}

/// Reads the record batches of a part file: all columns, or only those
/// named.
pub fn read_part(path: &Path, only: Option<&[&str]>) -> Result<Vec<RecordBatch>, SweepError> {
    let pq =
        |e: parquet::errors::ParquetError| SweepError::Parquet { path: path.to_path_buf(), message: e.to_string() };
    let f = fs::File::open(path).map_err(io("open", path))?;
    let mut b = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f).map_err(pq)?;
    if let Some(names) = only {
        let mask = parquet::arrow::ProjectionMask::columns(b.parquet_schema(), names.iter().copied());
        b = b.with_projection(mask);
    }
    let reader = b.build().map_err(pq)?;
    reader.map(|b| b.map_err(|e| SweepError::Parquet { path: path.to_path_buf(), message: e.to_string() })).collect()
}

/// A shard: part `p` belongs to shard `index` when `p % count == index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, in `0..count`.
    pub index: u64,
    /// Number of shards, >= 1.
    pub count: u64,
}

impl Default for Shard {
    fn default() -> Self {
        Shard { index: 0, count: 1 }
    }
}

impl Shard {
    /// Whether part `p` is this shard's.
    pub fn owns(&self, p: u64) -> bool {
        p % self.count == self.index
    }
    /// This shard's manifest file name.
    pub fn manifest_name(&self) -> String {
        if self.count == 1 {
            "_manifest.json".to_string()
        } else {
            format!("_manifest-shard-{}-of-{}.json", self.index, self.count)
        }
    }
    /// This shard's journal of parts finished since its manifest was last
    /// written: the manifest's name with `l` appended ([`read_journal`]).
    pub fn journal_name(&self) -> String {
        self.manifest_name() + "l"
    }
}

impl std::str::FromStr for Shard {
    type Err = SweepError;
    /// Parses `I/N` with `N >= 1` and `I < N`.
    fn from_str(s: &str) -> Result<Self, SweepError> {
        let bad = || SweepError::BadOption {
            option: "--shard",
            expected: "I/N with integers N >= 1 and 0 <= I < N (e.g. 0/4)",
            found: s.to_string(),
        };
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: u64 = i.trim().parse().map_err(|_| bad())?;
        let count: u64 = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// One finished part.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PartRecord {
    /// Part index.
    pub part: u64,
    /// Its file name.
    pub file: String,
    /// Its tallies.
    #[serde(flatten)]
    pub counts: Counts,
    /// The file as written: size in bytes, rows, and FNV-1a 64 of its
    /// bytes (hex). A resume counts the part as done only when the file
    /// still has this size and checksum; otherwise it is recomputed.
    pub bytes: u64,
    /// Rows of the file (points and gaits).
    pub rows: u64,
    /// FNV-1a 64 of the file's bytes, hex.
    pub fnv1a64: String,
}

impl PartRecord {
    /// The record of the part file `dir/file` just written.
    pub fn of_file(dir: &Path, part: u64, file: String, counts: Counts, rows: u64) -> Result<Self, SweepError> {
        let (bytes, fnv1a64) = file_digest(&dir.join(&file))?;
        Ok(PartRecord { part, file, counts, bytes, rows, fnv1a64 })
    }
    /// Whether `dir/file` is still the file this record describes.
    pub fn matches_file(&self, dir: &Path) -> bool {
        let path = dir.join(&self.file);
        fs::symlink_metadata(&path).is_ok_and(|m| m.is_file() && m.len() == self.bytes)
            && file_digest(&path).is_ok_and(|(_, h)| h == self.fnv1a64)
    }
}

/// Size and FNV-1a 64 (hex) of a file's bytes.
pub fn file_digest(path: &Path) -> Result<(u64, String), SweepError> {
    let bytes = fs::read(path).map_err(io("read", path))?;
    Ok((bytes.len() as u64, crate::hash::hex(crate::hash::fnv1a64(&bytes))))
}

/// The record of the parts a shard has finished.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// [`MANIFEST_FORMAT`].
    pub format: u32,
    /// Sweep name.
    pub sweep: String,
    /// Spec hash (hex).
    pub spec_hash: String,
    /// Tool version.
    pub tool_version: String,
    /// Analysis name.
    pub analysis: String,
    /// This shard.
    pub shard_index: u64,
    /// Number of shards.
    pub shard_count: u64,
    /// Parts of the whole sweep.
    pub n_parts: u64,
    /// Points of the whole sweep.
    pub n_points: u64,
    /// Finished parts, by part index.
    pub parts: Vec<PartRecord>,
    /// The flood fill, once it has run over the finished parts (unsharded
    /// `fixed-points` sweeps).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flood: Option<crate::flood::FloodStats>,
}

/// The part records of a journal (`_manifest*.jsonl`), one JSON object a
/// line, appended by a running shard as its parts finish. A line that does
/// not parse (the last one of a shard killed while appending it) is
/// skipped: a record counts only once its part file matches it anyway
/// ([`PartRecord::matches_file`]). A missing journal has no records.
pub fn read_journal(path: &Path) -> Result<Vec<PartRecord>, SweepError> {
    let text = match fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io("read", path)(e)),
    };
    Ok(text.lines().filter_map(|l| serde_json::from_str(l).ok()).collect())
}

impl Manifest {
    /// Writes it atomically to `dir`.
    pub fn write(&self, dir: &Path, name: &str) -> Result<(), SweepError> {
        let mut text = serde_json::to_string_pretty(self).map_err(|e| SweepError::Internal(e.to_string()))?;
        text.push('\n');
        write_bytes_atomic(dir, name, text.as_bytes())
    }
    /// Reads a manifest.
    pub fn read(path: &Path) -> Result<Manifest, SweepError> {
        let text = fs::read_to_string(path).map_err(io("read", path))?;
        serde_json::from_str(&text)
            .map_err(|e| SweepError::BadManifest { path: path.to_path_buf(), message: e.to_string() })
    }
}

/// Kinds of files this crate puts in a result folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OwnFile {
    /// `part-*.parquet`.
    Part,
    /// `_manifest*.json`.
    Manifest,
    /// `_manifest*.jsonl` ([`read_journal`]).
    Journal,
    /// `_spec.toml`.
    SpecCopy,
    /// `_points.parquet`.
    Points,
    /// `_schema.json`.
    Schema,
    /// `.<one of the above>.tmp`.
    Temp,
}

/// Classifies a file name of a result folder; `None` for foreign files.
pub fn classify(name: &str) -> Option<OwnFile> {
    if let Some((inner, _)) = temp_owner(name) {
        return classify(inner).map(|_| OwnFile::Temp);
    }
    if name.starts_with("part-") && name.ends_with(".parquet") {
        Some(OwnFile::Part)
    } else if name.starts_with("_manifest") && name.ends_with(".json") {
        Some(OwnFile::Manifest)
    } else if name.starts_with("_manifest") && name.ends_with(".jsonl") {
        Some(OwnFile::Journal)
    } else if name == SPEC_COPY {
        Some(OwnFile::SpecCopy)
    } else if name == crate::points::POINTS_FILE || name == crate::basin::BASINS_FILE {
        Some(OwnFile::Points)
    } else if name == SCHEMA_FILE {
        Some(OwnFile::Schema)
    } else {
        None
    }
}

/// The names of the regular files of `dir` (not recursive), sorted.
pub fn list(dir: &Path) -> Result<Vec<String>, SweepError> {
    let mut v = Vec::new();
    for e in fs::read_dir(dir).map_err(io("list", dir))? {
        let e = e.map_err(io("list", dir))?;
        if !e.file_type().map_err(io("list", dir))?.is_file() {
            continue;
        }
        if let Some(n) = e.file_name().to_str() {
            v.push(n.to_string());
        }
    }
    v.sort();
    Ok(v)
}

/// Removes every file this crate writes from `dir` (for `--fresh`); other
/// files are left alone.
pub fn clear(dir: &Path) -> Result<(), SweepError> {
    for name in list(dir)? {
        if classify(&name).is_some() {
            let p = dir.join(&name);
            fs::remove_file(&p).map_err(io("remove", &p))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_planted_temporary_file_or_symlink_is_never_written_through() {
        let dir = std::env::temp_dir().join(format!("fmch-output-plant-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        let victim = dir.join("victim.txt");
        fs::write(&victim, b"precious").unwrap();
        let tmp = dir.join(".x.tmp");
        #[cfg(unix)]
        std::os::unix::fs::symlink(&victim, &tmp).unwrap();
        #[cfg(not(unix))]
        fs::write(&tmp, b"planted").unwrap();
        let r = write_file_atomic(
            &dir.join("x"),
            &tmp,
            |t| fs::write(t, b"new").map_err(|e| sweep_io("write", t, e)),
            sweep_io,
        );
        assert!(r.is_err());
        assert_eq!(fs::read(&victim).unwrap(), b"precious");
        assert!(!dir.join("x").exists());
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_locks_keep_runs_of_one_shard_and_unsharded_runs_apart() {
        let dir = std::env::temp_dir().join(format!("fmch-output-lock-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        let s = |index, count| Shard { index, count };
        let a = lock_folder(&dir, s(0, 2)).unwrap();
        let b = lock_folder(&dir, s(1, 2)).unwrap();
        // The same shard again, or an unsharded run: refused, saying why.
        let e = lock_folder(&dir, s(0, 2)).unwrap_err();
        assert!(e.to_string().contains("shard 0/2 is running"), "{e}");
        let e = lock_folder(&dir, s(0, 1)).unwrap_err();
        assert!(matches!(e, SweepError::Busy { .. }), "{e}");
        drop((a, b));
        let whole = lock_folder(&dir, s(0, 1)).unwrap();
        assert!(lock_folder(&dir, s(1, 2)).unwrap_err().to_string().contains("unsharded run"));
        assert!(lock_folder(&dir, s(0, 1)).is_err());
        drop(whole);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn shard_parsing() {
        assert_eq!("1/4".parse::<Shard>().unwrap(), Shard { index: 1, count: 4 });
        for bad in ["4/4", "1/0", "1", "a/b", "-1/2", ""] {
            let e = bad.parse::<Shard>().unwrap_err();
            assert!(e.to_string().contains("--shard"), "{e}");
        }
    }

    #[test]
    fn classifies_own_files() {
        assert_eq!(classify("part-000001-000002.parquet"), Some(OwnFile::Part));
        assert_eq!(classify(".part-000001-000002.parquet.tmp"), Some(OwnFile::Temp));
        assert_eq!(classify("_manifest-shard-0-of-2.json"), Some(OwnFile::Manifest));
        assert_eq!(classify("_manifest.jsonl"), Some(OwnFile::Journal));
        assert_eq!(Shard { index: 1, count: 4 }.journal_name(), "_manifest-shard-1-of-4.jsonl");
        assert_eq!(classify(&Shard { index: 1, count: 4 }.journal_name()), Some(OwnFile::Journal));
        assert_eq!(classify("_spec.toml"), Some(OwnFile::SpecCopy));
        assert_eq!(classify("._spec.toml.tmp"), Some(OwnFile::Temp));
        assert_eq!(classify("_points.parquet"), Some(OwnFile::Points));
        assert_eq!(classify("._points.parquet.tmp"), Some(OwnFile::Temp));
        assert_eq!(classify("notes.txt"), None);
        assert_eq!(classify(".notes.tmp"), None);
        assert_eq!(classify("._spec.toml.4242-7.tmp"), Some(OwnFile::Temp));
        assert_eq!(temp_owner("._spec.toml.4242-7.tmp"), Some(("_spec.toml", Some(4242))));
        assert_eq!(temp_owner(".part-000001-000002.parquet.tmp"), Some(("part-000001-000002.parquet", None)));
        assert_eq!(temp_owner("part-1.parquet"), None);
        let t = temp_path(Path::new("d"), "_spec.toml");
        let n = t.file_name().unwrap().to_str().unwrap();
        assert_eq!(temp_owner(n), Some(("_spec.toml", Some(std::process::id()))));
        assert_ne!(temp_path(Path::new("d"), "x"), temp_path(Path::new("d"), "x"), "unique per call");
    }
}
