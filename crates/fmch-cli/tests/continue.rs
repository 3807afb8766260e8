//! End-to-end tests of `fmch continue`: folds are passed and printed, and
//! the `[initial]` table of `--config` seeds the first point.

use std::path::Path;

mod common;
use common::TempDir;

/// Runs `fmch` and returns its standard output; it must exit 0.
fn fmch(dir: &Path, args: &[&str]) -> String {
    let o = common::fmch(dir, args);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// The table rows of the summary: (speed, branch, y_h, dphi).
fn rows(out: &str) -> Vec<(f64, usize, f64, f64)> {
    out.lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            if f.len() != 7 {
                return None;
            }
            Some((f[0].parse().ok()?, f[1].parse().ok()?, f[2].parse().ok()?, f[3].parse().ok()?))
        })
        .collect()
}

#[test]
fn the_table_ii_family_is_followed_through_its_fold() {
    // The natural-parameter continuation ended between 1.1653 and 1.1672
    // m/s (README); pseudo-arclength passes the fold there.
    let dir = TempDir::new("fold");
    let out = fmch(&dir.0, &["continue", "--from", "1.1", "--to", "1.4", "--out", "b.parquet", "--plot", "b.png"]);
    let line = out.lines().find(|l| l.starts_with("fold at v = ")).unwrap_or_else(|| panic!("{out}"));
    assert!(line.ends_with("(the branch turns back; continuing on the other branch, branch 1)"), "{line}");
    let v: f64 = line["fold at v = ".len()..].split_whitespace().next().unwrap().parse().unwrap();
    assert!(v > 1.1653 && v < 1.1672, "{line}");
    let r = rows(&out);
    assert!(r.iter().any(|p| p.1 == 1 && p.0 < v), "{out}");
    assert!(r.windows(2).all(|w| w[1].1 >= w[0].1), "{out}");
    assert!(out.contains("first point from the gait search (walk seed)"), "{out}");
}

#[test]
fn the_initial_table_of_the_config_seeds_the_first_point() {
    // crates/fmch-sweep/tests/engine.rs: with k_N = 10, mu = 0.2, c = 0.4
    // two gaits coexist at 1.2 m/s, phi' of about 0.61 (the branch from
    // lower speeds) and 0.83 rad/s (the one the paper's initial condition
    // finds). A seed near the first one in [initial] must give it.
    let dir = TempDir::new("seed");
    let params = "[params]\nk_n = 10\nmu = 0.2\nc = 0.4\n";
    std::fs::write(dir.0.join("seeded.toml"), format!("{params}[initial]\ny_h = 0.912\nvx = 1.2\ndphi = 0.63\n"))
        .unwrap();
    std::fs::write(dir.0.join("plain.toml"), format!("{params}[initial]\nvx = 1.2\n")).unwrap();
    let start = |config: &str| {
        let out = fmch(
            &dir.0,
            &[
                "continue",
                "--config",
                config,
                "--seed-steps",
                "0",
                "--to",
                "1.19",
                "--to",
                "1.21",
                "--out",
                "c.parquet",
                "--plot",
                "c.png",
            ],
        );
        let r = rows(&out);
        let p = *r.iter().find(|p| p.0 == 1.2).unwrap_or_else(|| panic!("{out}"));
        (p, out)
    };
    let (seeded, out) = start("seeded.toml");
    assert!(out.contains("first point from the given initial state"), "{out}");
    assert!((seeded.3 - 0.61).abs() < 0.03, "{out}");
    let (plain, out) = start("plain.toml");
    assert!(out.contains("first point from the gait search (walk seed)"), "{out}");
    assert!((plain.3 - 0.83).abs() < 0.03, "{out}");
}
