//! The committed results under `results/` are what their commands produce at
//! this commit: a sample of their rows is rerun and must be equal, byte for
//! byte in every non-timing column. When the code changes, these fail until
//! the results are regenerated (`scripts/regenerate-results.sh`).

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn castaway(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_castaway"))
        .current_dir(root())
        .args(args)
        .output()
        .expect("the castaway binary runs")
}

/// The data lines of a CSV keyed by their first `key_cols` columns.
fn rows(path: &Path, key_cols: usize) -> Vec<(String, String)> {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .skip(1)
        .map(|l| {
            let key: Vec<&str> = l.split(',').take(key_cols).collect();
            (key.join(","), l.to_string())
        })
        .collect()
}

fn regenerate_hint(folder: &str) -> String {
    format!("{folder} was not made by this build: run scripts/regenerate-results.sh and commit")
}

/// Reruns `C = 3, N = 2` (and `C = 5, N = 1`) for seed indices 0..2 of a
/// committed sweep and compares the rows.
fn sweep_rows_reproduce(experiment: &str, folder: &str) {
    let committed = root().join(folder);
    let manifest = fs::read_to_string(committed.join("manifest.json")).unwrap();
    assert!(
        manifest.contains(castaway::fingerprint::CODE_HASH),
        "{}",
        regenerate_hint(folder)
    );
    let tmp = tempfile::tempdir().unwrap();
    for (c, n) in [("3", "2"), ("5", "1")] {
        let out: PathBuf = tmp.path().join(format!("c{c}n{n}"));
        let o = castaway(&[
            "sweep",
            experiment,
            "--castaways",
            c,
            "--agents",
            n,
            "--seeds",
            "0..2",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let all = rows(&committed.join("runs.csv"), 3);
        for (key, line) in rows(&out.join("runs.csv"), 3) {
            let stored = all
                .iter()
                .find(|(k, _)| *k == key)
                .unwrap_or_else(|| panic!("{folder}/runs.csv has no row {key}"));
            assert_eq!(&stored.1, &line, "{}: row {key}", regenerate_hint(folder));
        }
    }
}

#[test]
fn paper_study_rows_reproduce() {
    sweep_rows_reproduce("experiments/paper.toml", "results/paper");
}

#[test]
fn paper_robust_study_rows_reproduce() {
    sweep_rows_reproduce("experiments/paper-robust.toml", "results/paper-robust");
}

/// The committed showcases: the same mission files.
#[test]
fn showcases_reproduce() {
    for (scenario, folder) in [
        ("scenarios/paper-showcase.toml", "results/paper/showcase"),
        (
            "scenarios/paper-showcase-robust.toml",
            "results/paper-robust/showcase",
        ),
    ] {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("run");
        let o = castaway(&[
            "run",
            scenario,
            "--solver",
            "bnb",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        for f in ["agents.csv", "targets.csv", "measurements.csv"] {
            assert!(
                fs::read(out.join(f)).unwrap() == fs::read(root().join(folder).join(f)).unwrap(),
                "{f}: {}",
                regenerate_hint(folder)
            );
        }
    }
}

/// The committed solver comparison was made by this build: every row's cache
/// key carries the code fingerprint (`src/solve.rs`).
#[test]
fn solve_results_are_of_this_build() {
    let want = format!("code={}", castaway::fingerprint::CODE_HASH);
    for k in ["k3", "k5"] {
        let folder = format!("results/solve/{k}");
        let text = fs::read_to_string(root().join(&folder).join("instances.csv")).unwrap();
        let lines: Vec<&str> = text.lines().skip(1).collect();
        assert!(lines.len() >= 100, "{folder}: {} rows", lines.len());
        assert!(
            lines.iter().all(|l| l.contains(&want)),
            "{}",
            regenerate_hint(&folder)
        );
    }
}
