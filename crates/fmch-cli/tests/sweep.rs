//! `fmch sweep` as a child process: kill and resume, bad specs, options.
//! The survival analysis on small specs keeps this to seconds.

mod common;
use common::TempDir;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const FMCH: &str = env!("CARGO_BIN_EXE_fmch");

/// 2 hips x 4 mu x 12 speeds = 96 points, 24 parts of 4 points, 100 steps
/// each: about a second in debug, long enough to be killed half-way.
const SLOW: &str = r#"
name = "killme"
analysis = "survival"
hips = ["fmch", "linear"]
[[axis]]
name = "mu"
values = [0.3, 0.32, 0.34, 0.36]
[[axis]]
name = "speed"
linspace = { start = 0.8, stop = 1.35, num = 12 }
[survival]
steps = 100
[layout]
chunk_size = 4
chunks_per_part = 1
"#;

/// A fresh, empty folder for one test, removed when it passes.
fn scratch(name: &str) -> TempDir {
    TempDir::new(&format!("sweep-{name}"))
}

fn write_spec(dir: &Path, text: &str) -> PathBuf {
    let p = dir.join("spec.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn sweep(args: &[&str]) -> Output {
    Command::new(FMCH).arg("sweep").args(args).stdin(Stdio::null()).output().unwrap()
}

fn part_files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    match std::fs::read_dir(dir) {
        Err(_) => BTreeMap::new(),
        Ok(rd) => rd
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .filter(|n| n.starts_with("part-") && n.ends_with(".parquet"))
            .map(|n| (n.clone(), std::fs::read(dir.join(&n)).unwrap()))
            .collect(),
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn killed_run_resumes_to_the_same_table() {
    let base = scratch("kill");
    let spec = write_spec(&base, SLOW);
    let (full, killed) = (base.join("full"), base.join("killed"));

    // The reference: an uninterrupted run.
    let o = sweep(&[s(&spec), "--out", s(&full), "--threads", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = String::from_utf8_lossy(&o.stdout);
    assert!(summary.contains("killme: 96 points (96 computed, 0 resumed)"), "{summary}");
    let reference = part_files(&full.join("killme"));
    assert_eq!(reference.len(), 24);

    // Start again elsewhere, kill (SIGKILL) once a few parts exist; a run
    // that finished before the kill landed is tried again (up to 5 times),
    // so that the resume below is always exercised.
    let dir = killed.join("killme");
    let mut before = 0;
    for _attempt in 0..5 {
        let _ = std::fs::remove_dir_all(&killed);
        let mut child = Command::new(FMCH)
            .args(["sweep", s(&spec), "--out", s(&killed), "--threads", "1"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        while part_files(&dir).len() < 3 && t0.elapsed() < Duration::from_secs(60) {
            std::thread::sleep(Duration::from_millis(1));
        }
        child.kill().unwrap();
        child.wait().unwrap();
        before = part_files(&dir).len();
        assert!(before >= 3, "no part files after 60 s");
        if before < 24 {
            break;
        }
    }
    assert!(before < 24, "the run finished before every kill: the resume was not exercised");
    // Whatever was written before the kill is complete and final.
    for (name, bytes) in part_files(&dir) {
        assert_eq!(&bytes, &reference[&name], "{name} differs from the uninterrupted run");
    }

    // The parts the manifest and its journal list: every part record is
    // appended to the journal as its part finishes, so only a part whose
    // file was renamed into place just before the kill may be missing (one
    // at most, on 1 thread).
    let mut listed: Vec<u64> = fmch_sweep::Manifest::read(&dir.join("_manifest.json"))
        .map_or(vec![], |m| m.parts.iter().map(|r| r.part).collect());
    listed.extend(fmch_sweep::output::read_journal(&dir.join("_manifest.jsonl")).unwrap().iter().map(|r| r.part));
    listed.sort_unstable();
    listed.dedup();
    let listed = listed.len();
    assert!(listed <= before && listed + 1 >= before, "{listed} of {before} parts listed");

    let o = sweep(&[s(&spec), "--out", s(&killed), "--threads", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = String::from_utf8_lossy(&o.stdout);
    // Listed parts are resumed (4 points each); the others are recomputed,
    // with the same bytes.
    let resumed: usize = summary
        .split(" resumed")
        .next()
        .and_then(|h| h.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{summary}"));
    assert_eq!(resumed, 4 * listed, "{before} parts, {listed} listed: {summary}");
    assert!(part_files(&dir) == reference, "resumed table differs from the uninterrupted run");
    let leftovers: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

const SMALL: &str = r#"
name = "small"
analysis = "survival"
hips = ["fmch"]
[[axis]]
name = "mu"
values = [0.3, 0.34]
[survival]
steps = 1
"#;

fn refused(text: &str, key: &str) {
    let base = scratch(&format!("bad-{}", key.replace(['[', ']', '.'], "_")));
    let spec = write_spec(&base, text);
    let o = sweep(&[s(&spec), "--out", s(&base.join("out"))]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(key), "error does not name `{key}`: {err}");
    assert!(err.contains("spec.toml"), "error does not name the file: {err}");
    assert!(!base.join("out").exists(), "work started for a refused spec");
}

#[test]
fn bad_specs_are_refused_naming_the_key() {
    refused(&SMALL.replace("values =", "valuez ="), "valuez");
    refused(&SMALL.replace("[0.3, 0.34]", "[]"), "axis[mu].values");
    refused(&SMALL.replace("[0.3, 0.34]", "[0.3, 1.34]"), "axis[mu]");
    refused(&SMALL.replace("steps = 1", "steps = 0"), "survival.steps");
    refused(&SMALL.replace("\"fmch\"]", "\"fmhc\"]"), "hips[0]");
}

#[test]
fn options_and_dry_run() {
    let base = scratch("opts");
    let spec = write_spec(&base, SMALL);
    let out = base.join("out");
    let o = sweep(&[s(&spec), "--out", s(&out), "--shard", "2/2"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--shard"));
    let o = sweep(&[s(&spec), "--out", s(&out), "--threads", "0"]);
    assert_eq!(o.status.code(), Some(2));
    // Bounded thread count; only regular files are read as specs.
    let o = sweep(&[s(&spec), "--out", s(&out), "--threads", "100000"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("[1, 1024]"));
    #[cfg(unix)]
    {
        let o = sweep(&["/dev/zero", "--out", s(&out)]);
        assert_eq!(o.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&o.stderr).contains("not a regular file"));
    }
    assert!(!out.exists(), "work started for refused options");
    let o = sweep(&[s(&spec), "--dry-run", "--out", s(&out)]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("2 points in 1 chunks and 1 parts"), "{text}");
    // What the folder holds and an estimate from timed points; nothing written.
    assert!(text.contains("0 of 2 points done (0 of 1 parts)"), "{text}");
    assert!(text.contains("estimate: ") && text.contains("timed 2 points"), "{text}");
    assert!(!out.exists(), "--dry-run wrote {}", out.display());
    // Progress on a non-terminal (stderr is a pipe here): a start line and
    // a final line with the rate; none with --progress-every 0.
    let o = sweep(&[s(&spec), "--out", s(&out)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("[fmch sweep small] 2 points, 0 done by earlier runs"), "{err}");
    assert!(err.contains("[fmch sweep small] 2/2 points (100.0%)"), "{err}");
    let o = sweep(&[s(&spec), "--dry-run", "--out", s(&out)]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("2 of 2 points done (1 of 1 parts)") && text.contains("nothing left"), "{text}");
    let o = sweep(&[s(&spec), "--out", s(&out), "--progress-every", "0"]);
    assert!(o.status.success() && !String::from_utf8_lossy(&o.stderr).contains("[fmch sweep"));
    std::fs::remove_dir_all(&out).unwrap();
    // An output folder that cannot be created: exit 2, a message naming it.
    std::fs::write(base.join("file"), b"x").unwrap();
    let o = sweep(&[s(&spec), "--out", s(&base.join("file"))]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot create the output folder"));
    // Sharded runs into one folder, then a changed spec is refused.
    for sh in ["0/2", "1/2"] {
        let o = sweep(&[s(&spec), "--out", s(&out), "--shard", sh]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    write_spec(&base, &SMALL.replace("steps = 1", "steps = 2"));
    let o = sweep(&[s(&spec), "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--fresh"));
    let o = sweep(&[s(&spec), "--out", s(&out), "--fresh"]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("2 points (2 computed, 0 resumed)"));
}

#[test]
fn four_shards_at_once_into_one_folder_give_the_single_runs_files() {
    // The documented SLURM pattern: `for i in 0 1 2 3; do fmch sweep S --out
    // R --shard $i/4 & done; wait`, repeated; every round's union is the
    // single run's files, byte for byte, and nothing is left behind.
    let base = scratch("concurrent");
    let spec = write_spec(&base, SLOW);
    let single = base.join("single");
    let o = sweep(&[s(&spec), "--out", s(&single), "--threads", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let reference = part_files(&single.join("killme"));
    let spec_copy = std::fs::read(single.join("killme/_spec.toml")).unwrap();
    for round in 0..5 {
        let out = base.join(format!("round{round}"));
        let children: Vec<_> = (0..4)
            .map(|i| {
                Command::new(FMCH)
                    .args(["sweep", s(&spec), "--out", s(&out), "--threads", "1", "--shard", &format!("{i}/4")])
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        for c in children {
            let o = c.wait_with_output().unwrap();
            assert!(o.status.success(), "round {round}: {}", String::from_utf8_lossy(&o.stderr));
        }
        let dir = out.join("killme");
        assert!(part_files(&dir) == reference, "round {round}: the union differs from the single run");
        assert_eq!(std::fs::read(dir.join("_spec.toml")).unwrap(), spec_copy);
        let names: Vec<String> =
            std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        assert!(!names.iter().any(|n| n.ends_with(".tmp")), "round {round}: {names:?}");
        // The unsharded run afterwards finds everything done.
        let o = sweep(&[s(&spec), "--out", s(&out)]);
        assert!(String::from_utf8_lossy(&o.stdout).contains("(0 computed, 96 resumed)"), "{o:?}");
    }
    // --fresh on one shard removes only that shard's parts.
    let out = base.join("round0");
    let o = sweep(&[s(&spec), "--out", s(&out), "--shard", "1/4", "--fresh"]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("(24 computed, 0 resumed)"), "{o:?}");
    assert!(part_files(&out.join("killme")) == reference);
}

#[test]
fn a_second_run_of_the_same_shard_is_refused_while_the_first_runs() {
    let base = scratch("busy");
    let spec = write_spec(&base, &SLOW.replace("steps = 100", "steps = 400"));
    let out = base.join("out");
    let mut first = Command::new(FMCH)
        .args(["sweep", s(&spec), "--out", s(&out), "--threads", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait until the first run holds the folder (its spec copy exists).
    let t0 = Instant::now();
    while !out.join("killme/_spec.toml").exists() && t0.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(1));
    }
    let o = sweep(&[s(&spec), "--out", s(&out)]);
    let still_running = first.try_wait().unwrap().is_none();
    let err = String::from_utf8_lossy(&o.stderr);
    if still_running {
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("another `fmch sweep` is writing into"), "{err}");
    }
    assert!(first.wait().unwrap().success());
    assert!(still_running, "the first run ended before the second started: nothing was tested");
}

/// Output into a pipe whose reader has gone (`fmch sweep --dry-run | head
/// -1`, the reader closing first) ends the output quietly: exit status 0,
/// no panic. Before, `println!` panicked ("failed printing to stdout:
/// Broken pipe") and the exit status was 101.
#[test]
fn a_closed_stdout_pipe_is_not_a_panic() {
    let base = scratch("pipe");
    let spec = write_spec(&base, SLOW);
    let mut child = Command::new(FMCH)
        .args(["sweep", s(&spec), "--out", s(&base), "--dry-run"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Closed before the child has started writing (it plans and times
    // points first), so its first write fails with EPIPE.
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{:?}: {err}", o.status);
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn the_portable_and_the_wide_kernels_write_the_same_tables() {
    // `FMCH_ISA=portable` runs the integrator's portable kernels instead of
    // its x86-64-v3 ones (fmch_model::integrator::isa); the two must give
    // the same bits, so the same part files byte for byte, through the gait
    // search, Newton, multipliers and descriptors. On a processor without
    // x86-64-v3 both runs are portable and this compares a run with itself.
    let base = scratch("isa");
    let spec = write_spec(
        &base,
        r#"
name = "isa"
analysis = "fixed-points"
hips = ["fmch", "linear"]
[[axis]]
name = "psi0"
values = [0.0, 0.05]
[[axis]]
name = "speed"
values = [0.9, 1.1]
"#,
    );
    let run = |dir: &str, portable: bool| {
        let out = base.join(dir);
        let mut c = Command::new(FMCH);
        c.args(["sweep", s(&spec), "--out", s(&out), "--threads", "1", "--no-plots"]).stdin(Stdio::null());
        if portable {
            c.env("FMCH_ISA", "portable");
        } else {
            c.env_remove("FMCH_ISA");
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        part_files(&out.join("isa"))
    };
    let portable = run("portable", true);
    let wide = run("wide", false);
    assert!(!portable.is_empty());
    assert!(portable == wide, "the part files differ between FMCH_ISA=portable and the default");
}
