//! Provenance per row, not per render (issue 21): the environment that made a
//! row is stored with it (`env` column, `environments.json`), a report lists
//! every environment its rows came from and never the renderer's, and a
//! resume with nothing to do leaves every file of the folder byte-identical,
//! even when the resuming process runs in another environment (here: without
//! `git` and `rustc` on PATH, a second later). And `compare`'s seed indices
//! never collapse two scenarios that differ only in their seed.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BASE: &str = r#"
name = "tiny"
[castaways]
count = 3
centre = [20.0, 20.0]
spread = 5.0
[fleet]
count = 2
placement_radius = 10.0
"#;

const EXPERIMENT: &str = r#"
name = "tiny"
scenario = "base.toml"
solver = "greedy"
master_seed = 11
seeds = 2
steps = 15
[grid]
castaways = [3]
agents = [1, 2]
"#;

/// Runs castaway; `bare` runs it with an empty PATH (another environment:
/// no git, no rustc).
fn castaway(args: &[&str], bare: bool) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_castaway"));
    c.args(args);
    if bare {
        c.env("PATH", "");
    }
    let o = c.output().expect("the castaway binary runs");
    assert!(
        o.status.success(),
        "castaway {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Every file under `dir` (relative path → bytes).
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_path_buf();
                out.insert(rel, fs::read(&p).unwrap());
            }
        }
    }
    out
}

fn assert_unchanged(before: &BTreeMap<PathBuf, Vec<u8>>, dir: &Path) {
    let after = snapshot(dir);
    assert_eq!(
        before.keys().collect::<Vec<_>>(),
        after.keys().collect::<Vec<_>>(),
        "the resume added or removed files"
    );
    for (f, bytes) in before {
        assert!(
            after[f] == *bytes,
            "{} changed on a resume with nothing to do:\n--- before\n{}\n--- after\n{}",
            f.display(),
            String::from_utf8_lossy(bytes),
            String::from_utf8_lossy(&after[f])
        );
    }
}

/// The environment ids of `environments.json`.
fn env_ids(dir: &Path) -> Vec<String> {
    let v: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(dir.join("environments.json")).unwrap()).unwrap();
    v.as_object().unwrap().keys().cloned().collect()
}

/// The distinct values of column `col` of a CSV file.
fn column(path: &Path, col: &str) -> Vec<String> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let i = r.headers().unwrap().iter().position(|h| h == col).unwrap();
    let mut v: Vec<String> = r.records().map(|rec| rec.unwrap()[i].to_string()).collect();
    v.sort();
    v.dedup();
    v
}

fn pause() {
    // Past the next second, so a date taken at render time would differ.
    std::thread::sleep(std::time::Duration::from_millis(1100));
}

#[test]
fn a_sweep_resumed_with_nothing_to_do_changes_no_byte() {
    let dir = tempfile::tempdir().unwrap();
    fs::write(dir.path().join("base.toml"), BASE).unwrap();
    let exp = dir.path().join("exp.toml");
    fs::write(&exp, EXPERIMENT).unwrap();
    let out = dir.path().join("out");
    castaway(&["sweep", s(&exp), "--out", s(&out)], false);
    let ids = env_ids(&out);
    assert_eq!(ids.len(), 1);
    assert_eq!(column(&out.join("timing.csv"), "env"), ids);
    let report = fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains(&format!("`{}`", ids[0])), "{report}");
    assert!(!report.contains("this invocation"), "{report}");
    let before = snapshot(&out);
    pause();
    castaway(&["sweep", s(&exp), "--out", s(&out)], true);
    assert_unchanged(&before, &out);
}

#[test]
fn a_solve_resumed_with_nothing_to_do_changes_no_byte() {
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path().join("lib");
    fs::create_dir_all(&lib).unwrap();
    for name in [
        "k3-c01-n01-dense-t0000-a00.json",
        "k3-c02-n03-sparse-t0010-a01.json",
    ] {
        fs::copy(Path::new("scenarios/instances").join(name), lib.join(name)).unwrap();
    }
    let out = dir.path().join("out");
    let args = [
        "solve",
        "--instances",
        s(&lib),
        "--solvers",
        "greedy,bnb",
        "--repeats",
        "1",
        "--out",
        s(&out),
    ];
    castaway(&args, false);
    let ids = env_ids(&out);
    assert_eq!(column(&out.join("instances.csv"), "env"), ids);
    let report = fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains(&format!("`{}`", ids[0])), "{report}");
    assert!(report.contains("instance content fingerprint"), "{report}");
    assert!(!report.contains("not recorded ("), "{report}");
    let before = snapshot(&out);
    pause();
    castaway(&args, true);
    assert_unchanged(&before, &out);
}

/// Shards run in two environments and merged: the merged report lists both,
/// with their mission counts, and `environments.json` holds both.
#[test]
fn a_merge_lists_the_environments_of_all_its_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let sc = dir.path().join("tiny.toml");
    fs::write(&sc, BASE).unwrap();
    let (p, q, m) = (
        dir.path().join("p"),
        dir.path().join("q"),
        dir.path().join("m"),
    );
    let compare = |out: &Path, seeds: &str, bare: bool| {
        castaway(
            &[
                "compare",
                "--scenarios",
                s(&sc),
                "--solvers",
                "greedy",
                "--seeds",
                seeds,
                "--steps",
                "10",
                "--out",
                s(out),
            ],
            bare,
        )
    };
    compare(&p, "0..2", false);
    compare(&q, "2..3", true);
    let (a, b) = (env_ids(&p), env_ids(&q));
    assert_ne!(a, b, "an empty PATH is another environment");
    castaway(&["merge", s(&p), s(&q), "--out", s(&m)], false);
    let mut both = [a, b].concat();
    both.sort();
    assert_eq!(env_ids(&m), both);
    assert_eq!(column(&m.join("timing.csv"), "env"), both);
    let report = fs::read_to_string(m.join("report.md")).unwrap();
    assert!(
        report.contains("The 3 missions of this folder were made in 2 environment(s)"),
        "{report}"
    );
    for id in &both {
        assert!(report.contains(&format!("`{id}`")), "{report}");
    }
    assert!(report.contains("| rustc (on PATH) |"), "{report}");
    assert!(
        report.contains("unknown"),
        "the bare shard's rustc: {report}"
    );
    // A resume of the merged folder with nothing to do changes nothing.
    let before = snapshot(&m);
    pause();
    compare(&m, "0..3", false);
    assert_unchanged(&before, &m);
}

/// The `master_seed` column of a comparison, by (scenario, seed index).
fn master_seeds(dir: &Path) -> BTreeMap<(String, String), String> {
    let mut r = csv::Reader::from_path(dir.join("runs.csv")).unwrap();
    let h = r.headers().unwrap().clone();
    let at = |n: &str| h.iter().position(|x| x == n).unwrap();
    let (sc, seed, master) = (at("scenario"), at("seed"), at("master_seed"));
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            (
                (rec[sc].to_string(), rec[seed].to_string()),
                rec[master].to_string(),
            )
        })
        .collect()
}

/// Two scenarios that differ only in their seed fly different missions at
/// every seed index, and index 0 flies each scenario's own seed.
#[test]
fn compare_seeds_never_collapse_two_scenarios() {
    let dir = tempfile::tempdir().unwrap();
    let sc = dir.path().join("scenarios");
    fs::create_dir_all(&sc).unwrap();
    fs::write(sc.join("a.toml"), format!("{BASE}[seeds]\nmaster = 14\n")).unwrap();
    fs::write(
        sc.join("b.toml"),
        format!("{BASE}[seeds]\nmaster = 0\n").replace("name = \"tiny\"", "name = \"tiny-b\""),
    )
    .unwrap();
    let out = dir.path().join("out");
    castaway(
        &[
            "compare",
            "--scenarios",
            s(&sc),
            "--solvers",
            "greedy",
            "--seeds",
            "0..3",
            "--steps",
            "15",
            "--out",
            s(&out),
        ],
        false,
    );
    let seeds = master_seeds(&out);
    assert_eq!(seeds[&("tiny".into(), "0".into())], "14");
    assert_eq!(seeds[&("tiny-b".into(), "0".into())], "0");
    let text = fs::read_to_string(out.join("runs.csv")).unwrap();
    let figures = |scenario: &str, index: &str| -> String {
        let line = text
            .lines()
            .find(|l| l.starts_with(&format!("{scenario},greedy,{index},")))
            .unwrap();
        // The figures after the key and the master seed.
        line.splitn(5, ',').nth(4).unwrap().to_string()
    };
    for i in ["0", "1", "2"] {
        assert_ne!(
            seeds[&("tiny".into(), i.into())],
            seeds[&("tiny-b".into(), i.into())]
        );
        assert_ne!(figures("tiny", i), figures("tiny-b", i), "seed index {i}");
    }
    // Index 0 is the mission `castaway run` flies on the scenario's own seed.
    let run = dir.path().join("run");
    castaway(
        &[
            "run",
            s(&sc.join("a.toml")),
            "--solver",
            "greedy",
            "--steps",
            "15",
            "--out",
            s(&run),
        ],
        false,
    );
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["seed"], 14, "{summary}");
}

/// The README's main job flies the showcase's documented seed: the seed in
/// its description is its `seeds.master`, and the main-job command's seed
/// indices start at 0.
#[test]
fn the_main_job_flies_the_showcase_seed() {
    let text = fs::read_to_string("scenarios/paper-showcase-robust.toml").unwrap();
    let v: toml::Value = toml::from_str(&text).unwrap();
    let master = v["seeds"]["master"].as_integer().unwrap();
    let description = v["description"].as_str().unwrap();
    assert!(
        description.contains(&format!("seed {master},")),
        "{description}"
    );
    let readme = fs::read_to_string("README.md").unwrap();
    let line = readme
        .lines()
        .find(|l| l.starts_with("cargo run --release -- compare --scenarios scenarios/ "))
        .expect("the main-job command");
    let seeds = line
        .split("--seeds ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .unwrap();
    assert!(
        seeds.starts_with("0..") || seeds == "0",
        "the main job's seed indices `{seeds}` leave out index 0, the scenarios' own seeds"
    );
}
