//! Experiments (`castaway sweep`, `merge`, `compare`) lose nothing and depend on
//! nothing but their inputs: an interrupted sweep resumed, a sharded sweep
//! merged, a sweep on 1 or 2 threads and a cell rerun alone all end with the
//! same `runs.csv` bytes; malformed experiment files are refused with exit
//! code 2 and a message naming the field. Tiny grids (greedy, 25 steps) keep
//! this fast.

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
seeds = 3
steps = 25
[grid]
castaways = [3, 4]
agents = [1, 2, 3]
"#;

/// Data files that must be byte-identical between equivalent runs.
const CANONICAL: &[&str] = &["runs.csv", "separations.csv", "manifest.json"];

fn castaway(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_castaway"))
        .args(args)
        .output()
        .expect("the castaway binary runs")
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A folder with `base.toml` and `exp.toml` (`experiment` text).
fn fixture(experiment: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    fs::write(dir.path().join("base.toml"), BASE).unwrap();
    let exp = dir.path().join("exp.toml");
    fs::write(&exp, experiment).unwrap();
    (dir, exp)
}

/// Runs `castaway sweep exp --out out extra…`, asserts success, returns stdout.
fn sweep(exp: &Path, out: &Path, extra: &[&str]) -> String {
    let mut args = vec!["sweep", s(exp), "--out", s(out)];
    args.extend_from_slice(extra);
    let o = castaway(&args);
    assert!(
        o.status.success(),
        "sweep {extra:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The number after `word` in a line like "ran 18 missions, skipped 0 …".
fn count_after(text: &str, word: &str) -> usize {
    let rest = &text[text
        .find(word)
        .unwrap_or_else(|| panic!("no `{word}` in {text}"))
        + word.len()..];
    rest.split_whitespace().next().unwrap().parse().unwrap()
}

fn data_lines(path: &Path) -> Vec<String> {
    fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(str::to_string)
        .collect()
}

fn assert_same_files(a: &Path, b: &Path, files: &[&str]) {
    for f in files {
        let x = fs::read(a.join(f)).unwrap_or_else(|e| panic!("{}: {e}", a.join(f).display()));
        let y = fs::read(b.join(f)).unwrap_or_else(|e| panic!("{}: {e}", b.join(f).display()));
        assert!(
            x == y,
            "{f} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

#[test]
fn full_sweep_writes_every_mission_once() {
    let (dir, exp) = fixture(EXPERIMENT);
    let a = dir.path().join("a");
    let out = sweep(&exp, &a, &["--jobs", "2"]);
    assert_eq!(count_after(&out, "ran"), 18);
    let rows = data_lines(&a.join("runs.csv"));
    assert_eq!(rows.len(), 18);
    assert_eq!(data_lines(&a.join("separations.csv")).len(), 18);
    assert_eq!(data_lines(&a.join("timing.csv")).len(), 18);
    // Canonical order: castaways, agents, seed index.
    assert!(rows[0].starts_with("3,1,0,greedy,"), "{}", rows[0]);
    assert!(rows[17].starts_with("4,3,2,greedy,"), "{}", rows[17]);
    // One agent has no separation; more agents do.
    let header = fs::read_to_string(a.join("runs.csv")).unwrap();
    let header: Vec<&str> = header.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "min_separation").unwrap();
    assert_eq!(rows[0].split(',').nth(col), Some(""));
    assert!(rows[3].split(',').nth(col).unwrap().parse::<f64>().unwrap() > 0.0);
    for f in [
        "report.md",
        "covariance.svg",
        "separation.svg",
        "cells/C4-N3.toml",
    ] {
        assert!(a.join(f).is_file(), "{f} missing");
    }
    let report = fs::read_to_string(a.join("report.md")).unwrap();
    for needle in [
        "### Track loss and GOSPA",
        "lost at end",
        "; median ",
        "median RMSE",
    ] {
        assert!(report.contains(needle), "report lacks `{needle}`");
    }
    // Common random numbers: seed index i has the same seed in every cell.
    let seed_of = |row: &str| row.split(',').nth(4).unwrap().to_string();
    assert_eq!(seed_of(&rows[0]), seed_of(&rows[3]));
    assert_ne!(seed_of(&rows[0]), seed_of(&rows[1]));
}

#[test]
fn interrupted_sweep_resumed_equals_uninterrupted() {
    let (dir, exp) = fixture(EXPERIMENT);
    let a = dir.path().join("a");
    sweep(&exp, &a, &["--jobs", "2"]);

    // Interrupted by running parts of the grid first, then the whole.
    let b = dir.path().join("b");
    assert_eq!(
        count_after(&sweep(&exp, &b, &["--castaways", "4"]), "ran"),
        9
    );
    assert_eq!(
        count_after(
            &sweep(&exp, &b, &["--agents", "2", "--seeds", "1..3"]),
            "ran"
        ),
        2
    );
    let out = sweep(&exp, &b, &[]);
    assert_eq!(count_after(&out, "ran"), 7);
    assert_eq!(count_after(&out, "skipped"), 11);
    assert_same_files(&a, &b, CANONICAL);

    // Killed mid-write: files cut in the middle of a line, at different points.
    let c = dir.path().join("c");
    fs::create_dir_all(&c).unwrap();
    for f in ["manifest.json", "timing.csv"] {
        fs::copy(a.join(f), c.join(f)).unwrap();
    }
    let runs = fs::read(a.join("runs.csv")).unwrap();
    let cut = runs.len() * 3 / 5;
    assert_ne!(runs[cut - 1], b'\n');
    fs::write(c.join("runs.csv"), &runs[..cut]).unwrap();
    let seps = fs::read(a.join("separations.csv")).unwrap();
    fs::write(c.join("separations.csv"), &seps[..seps.len() / 2 + 3]).unwrap();
    let out = sweep(&exp, &c, &["--jobs", "2"]);
    let ran = count_after(&out, "ran");
    assert!(ran > 0 && ran < 18, "resume reran {ran} missions: {out}");
    assert_eq!(count_after(&out, "skipped"), 18 - ran);
    assert_same_files(&a, &c, CANONICAL);

    // Already complete: nothing runs, nothing changes.
    let out = sweep(&exp, &c, &[]);
    assert_eq!(count_after(&out, "ran"), 0);
    assert_same_files(&a, &c, CANONICAL);
    // --rerun recomputes everything, to the same bytes.
    let out = sweep(&exp, &c, &["--rerun"]);
    assert_eq!(count_after(&out, "ran"), 18);
    assert_same_files(&a, &c, CANONICAL);
}

#[test]
fn merged_shards_equal_one_run() {
    let (dir, exp) = fixture(EXPERIMENT);
    let a = dir.path().join("a");
    sweep(&exp, &a, &[]);
    let mut shards = Vec::new();
    let mut total = 0;
    for i in 1..=3 {
        let d = dir.path().join(format!("shard{i}"));
        let out = sweep(&exp, &d, &["--shard", &format!("{i}/3"), "--jobs", "1"]);
        let ran = count_after(&out, "ran");
        assert_eq!(ran, 6, "shard {i}/3 of 18 missions");
        assert_eq!(data_lines(&d.join("runs.csv")).len(), 6);
        total += ran;
        shards.push(d);
    }
    assert_eq!(total, 18);
    let m = dir.path().join("merged");
    let mut args = vec!["merge"];
    args.extend(shards.iter().map(|d| s(d)));
    args.extend(["--out", s(&m)]);
    let o = castaway(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_files(&a, &m, CANONICAL);
    assert_same_files(&a, &m, &["cells/C3-N1.toml", "cells/C4-N3.toml"]);
    assert_eq!(data_lines(&m.join("timing.csv")).len(), 18);
    assert!(m.join("report.md").is_file());

    // Merging folders of different experiments is refused.
    let (dir2, exp2) = fixture(&EXPERIMENT.replace("master_seed = 11", "master_seed = 12"));
    let other = dir2.path().join("other");
    sweep(&exp2, &other, &["--castaways", "3", "--agents", "1"]);
    let o = castaway(&[
        "merge",
        s(&shards[0]),
        s(&other),
        "--out",
        s(&dir.path().join("bad")),
    ]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn one_thread_equals_two_threads() {
    let (dir, exp) = fixture(EXPERIMENT);
    let one = dir.path().join("one");
    let two = dir.path().join("two");
    sweep(&exp, &one, &["--jobs", "1"]);
    sweep(&exp, &two, &["--jobs", "2"]);
    assert_same_files(&one, &two, CANONICAL);
    assert!(!data_lines(&one.join("runs.csv")).is_empty());
}

#[test]
fn a_cell_rerun_alone_equals_its_rows_in_the_full_sweep() {
    let (dir, exp) = fixture(EXPERIMENT);
    let a = dir.path().join("a");
    sweep(&exp, &a, &[]);
    let e = dir.path().join("e");
    let out = sweep(
        &exp,
        &e,
        &["--castaways", "4", "--agents", "2", "--seeds", "1..2"],
    );
    assert_eq!(count_after(&out, "ran"), 1);
    let alone = data_lines(&e.join("runs.csv"));
    assert_eq!(alone.len(), 1);
    assert!(alone[0].starts_with("4,2,1,greedy,"), "{}", alone[0]);
    let full = data_lines(&a.join("runs.csv"));
    assert!(
        full.contains(&alone[0]),
        "{} not among the full sweep's rows",
        alone[0]
    );
    let seps = data_lines(&e.join("separations.csv"));
    assert!(data_lines(&a.join("separations.csv")).contains(&seps[0]));

    // And `castaway run` on the cell's scenario with the row's seed reproduces it.
    let header = fs::read_to_string(a.join("runs.csv")).unwrap();
    let header: Vec<&str> = header.lines().next().unwrap().split(',').collect();
    let fields: Vec<&str> = alone[0].split(',').collect();
    let get = |name: &str| fields[header.iter().position(|h| *h == name).unwrap()];
    let run_dir = dir.path().join("run");
    let o = castaway(&[
        "run",
        s(&e.join("cells/C4-N2.toml")),
        "--seed",
        get("seed"),
        "--solver",
        "greedy",
        "--out",
        s(&run_dir),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(run_dir.join("summary.json")).unwrap()).unwrap();
    let m = &summary["metrics"];
    assert_eq!(
        m["avg_trace"].as_f64().unwrap(),
        get("avg_trace").parse::<f64>().unwrap()
    );
    assert_eq!(
        m["rmse"].as_f64().unwrap(),
        get("rmse").parse::<f64>().unwrap()
    );
    for key in ["median_trace", "lost_fraction", "gospa", "gospa_median"] {
        assert_eq!(
            m[key].as_f64().unwrap(),
            get(key).parse::<f64>().unwrap(),
            "{key}"
        );
    }
    for key in ["lost_final", "reacquisitions"] {
        assert_eq!(
            m[key].as_u64().unwrap(),
            get(key).parse::<u64>().unwrap(),
            "{key}"
        );
    }
    assert_eq!(
        m["lost_final_targets"].as_array().unwrap().len() as u64,
        m["lost_final"].as_u64().unwrap()
    );
    assert_eq!(m["gospa_per_step"].as_array().unwrap().len(), 25);
    let console = String::from_utf8_lossy(&o.stdout);
    for needle in [
        "median tr(P)",
        "lost at the end",
        "of target-steps",
        "mean GOSPA",
    ] {
        assert!(
            console.contains(needle),
            "run's summary lacks `{needle}`: {console}"
        );
    }
}

/// Rewrites `dir/runs.csv` as a castaway from before the track-loss columns
/// wrote it: every line cut after the key columns and the old quality columns.
fn make_old_runs_csv(dir: &Path) {
    let path = dir.join("runs.csv");
    let text = fs::read_to_string(&path).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let keep = header.iter().position(|h| *h == "floor_ratio").unwrap() + 1;
    assert_eq!(
        header.len() - keep,
        6,
        "columns after floor_ratio: {header:?}"
    );
    let old: String = text
        .lines()
        .map(|l| l.split(',').take(keep).collect::<Vec<_>>().join(",") + "\n")
        .collect();
    fs::write(&path, old).unwrap();
}

#[test]
fn folders_of_an_older_version_are_refused_or_recomputed() {
    // A sweep folder whose runs.csv lacks the new columns.
    let (dir, exp) = fixture(EXPERIMENT);
    let a = dir.path().join("a");
    let part = ["--castaways", "3", "--agents", "1"];
    sweep(&exp, &a, &part);
    let new = fs::read(a.join("runs.csv")).unwrap();
    make_old_runs_csv(&a);
    let old = fs::read(a.join("runs.csv")).unwrap();
    let mut args = vec!["sweep", s(&exp), "--out", s(&a)];
    args.extend(part);
    let o = castaway(&args);
    assert_eq!(o.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("runs.csv") && stderr.contains("header") && stderr.contains("--rerun"),
        "{stderr}"
    );
    // Nothing was rewritten, and merge refuses the folder too.
    assert_eq!(fs::read(a.join("runs.csv")).unwrap(), old);
    let o = castaway(&["merge", s(&a), "--out", s(&dir.path().join("m"))]);
    assert_eq!(o.status.code(), Some(2));
    // --rerun recomputes the missions to the current columns.
    let mut rerun = part.to_vec();
    rerun.push("--rerun");
    assert_eq!(count_after(&sweep(&exp, &a, &rerun), "ran"), 3);
    assert_eq!(fs::read(a.join("runs.csv")).unwrap(), new);

    // The same for a comparison folder.
    let sc = dir.path().join("base.toml");
    let c = dir.path().join("c");
    let compare = |extra: &[&str]| {
        let mut args = vec![
            "compare",
            "--scenarios",
            s(&sc),
            "--solvers",
            "greedy",
            "--seeds",
            "0..2",
            "--steps",
            "20",
            "--out",
            s(&c),
        ];
        args.extend_from_slice(extra);
        castaway(&args)
    };
    assert!(compare(&[]).status.success());
    let new = fs::read(c.join("runs.csv")).unwrap();
    make_old_runs_csv(&c);
    let o = compare(&[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("runs.csv"));
    let o = compare(&["--rerun"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(count_after(&String::from_utf8_lossy(&o.stdout), "ran"), 2);
    assert_eq!(fs::read(c.join("runs.csv")).unwrap(), new);
}

/// Runs a sweep of `experiment` and returns (exit code, stderr); the output folder must not appear.
fn refused(experiment: &str) -> (Option<i32>, String) {
    let (dir, exp) = fixture(experiment);
    let out = dir.path().join("out");
    let o = castaway(&["sweep", s(&exp), "--out", s(&out)]);
    assert!(
        !out.exists(),
        "a refused experiment wrote {}",
        out.display()
    );
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn malformed_experiments_exit_2_naming_the_field() {
    let cases: Vec<(String, &str)> = vec![
        (
            EXPERIMENT.replace("seeds = 3", "seeds = 3\ncolour = \"red\""),
            "colour",
        ),
        (EXPERIMENT.replace("seeds = 3", "seeds = 0"), "seeds"),
        (
            EXPERIMENT.replace("castaways = [3, 4]", "castaways = []"),
            "grid.castaways",
        ),
        (
            EXPERIMENT.replace("agents = [1, 2, 3]", "agents = [-1, 2]"),
            "grid.agents",
        ),
        (
            EXPERIMENT.replace("agents = [1, 2, 3]", "agents = [1, 1]"),
            "grid.agents",
        ),
        (
            EXPERIMENT.replace("master_seed = 11", "master_seed = -3"),
            "master_seed",
        ),
        (EXPERIMENT.replace("steps = 25", "steps = 0"), "steps"),
        (
            EXPERIMENT.replace("\"greedy\"", "\"no-such-solver\""),
            "solver",
        ),
        (
            EXPERIMENT.replace("\"base.toml\"", "\"missing.toml\""),
            "scenario",
        ),
        (
            EXPERIMENT.replace(
                "[grid]\ncastaways = [3, 4]\nagents = [1, 2, 3]\n",
                "[grid]\n",
            ),
            "grid",
        ),
        (
            format!("{EXPERIMENT}[grid.fields]\n\"fleet.placement_radius\" = [5.0, -1.0]\n"),
            "fleet.placement_radius",
        ),
        (
            format!("{EXPERIMENT}[grid.fields]\n\"fleet.count\" = [2]\n"),
            "grid.fields",
        ),
        (
            format!("{EXPERIMENT}[grid.fields]\n\"uav.mass\" = []\n"),
            "grid.fields",
        ),
    ];
    for (text, field) in &cases {
        let (code, stderr) = refused(text);
        assert_eq!(code, Some(2), "exit code for `{field}`: {stderr}");
        assert!(
            stderr.contains(field),
            "message for `{field}` does not name it: {stderr}"
        );
        assert!(
            stderr.contains("exp.toml"),
            "message does not name the file: {stderr}"
        );
    }
}

#[test]
fn bad_arguments_and_foreign_folders_exit_2() {
    let (dir, exp) = fixture(EXPERIMENT);
    let out = dir.path().join("o");
    for (args, what) in [
        (vec!["--shard", "0/2"], "--shard"),
        (vec!["--shard", "3/2"], "--shard"),
        (vec!["--seeds", "2..9"], "--seeds"),
        (vec!["--castaways", "7"], "--castaways"),
        (vec!["--jobs", "0"], "--jobs"),
    ] {
        let mut a = vec!["sweep", s(&exp), "--out", s(&out)];
        a.extend(args);
        let o = castaway(&a);
        assert_eq!(o.status.code(), Some(2), "{what}");
        assert!(String::from_utf8_lossy(&o.stderr).contains(what), "{what}");
    }
    // A folder holding another experiment's results is not mixed into.
    sweep(&exp, &out, &["--castaways", "3", "--agents", "1"]);
    fs::write(&exp, EXPERIMENT.replace("steps = 25", "steps = 30")).unwrap();
    let o = castaway(&["sweep", s(&exp), "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("manifest.json"));
    // … unless asked to discard them.
    let text = sweep(
        &exp,
        &out,
        &["--rerun", "--castaways", "3", "--agents", "1"],
    );
    assert_eq!(count_after(&text, "ran"), 3);
    assert!(data_lines(&out.join("runs.csv"))[0].contains(",30,"));
}

fn compare_seeds(scenarios: &Path, out: &Path, seeds: &str) {
    let o = castaway(&[
        "compare",
        "--scenarios",
        s(scenarios),
        "--solvers",
        "greedy,centroid",
        "--seeds",
        seeds,
        "--steps",
        "20",
        "--out",
        s(out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn compare_runs_every_solver_on_the_same_seeds_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let sc = dir.path().join("scenarios");
    fs::create_dir_all(&sc).unwrap();
    fs::write(sc.join("a.toml"), BASE).unwrap();
    fs::write(
        sc.join("b.toml"),
        BASE.replace("name = \"tiny\"", "name = \"tiny-three\"")
            .replace("count = 2", "count = 3"),
    )
    .unwrap();
    let compare = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "compare",
            "--scenarios",
            s(&sc),
            "--solvers",
            "greedy,centroid",
            "--seeds",
            "0..3",
            "--steps",
            "20",
            "--out",
            s(out),
        ];
        args.extend_from_slice(extra);
        let o = castaway(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let one = dir.path().join("one");
    let two = dir.path().join("two");
    assert_eq!(count_after(&compare(&one, &["--jobs", "1"]), "ran"), 12);
    compare(&two, &["--jobs", "2"]);
    assert_same_files(&one, &two, &["runs.csv", "manifest.json"]);
    let rows = data_lines(&one.join("runs.csv"));
    assert_eq!(rows.len(), 12);
    // Seed index 0 flies the scenario's own seeds.master (0 here).
    assert!(
        rows[0].starts_with("tiny,centroid,0,0,3,2,20,"),
        "{}",
        rows[0]
    );
    assert!(
        rows[11].starts_with("tiny-three,greedy,2,") && rows[11].contains(",3,3,20,"),
        "{}",
        rows[11]
    );
    // Resume: nothing to do.
    let out = compare(&one, &[]);
    assert_eq!(count_after(&out, "ran"), 0);
    assert_eq!(count_after(&out, "skipped"), 12);
    assert_same_files(&one, &two, &["runs.csv"]);
    let report = fs::read_to_string(one.join("report.md")).unwrap();
    for needle in [
        "Paired ratios to `greedy`",
        "Shifted geometric mean",
        "| `tiny-three` | `centroid` | 3 |",
        "median avg tr(P)",
        "median RMSE (m)",
        "lost at end",
        "GOSPA mean / median (m)",
        "CPU",
        "rustc",
    ] {
        assert!(report.contains(needle), "report lacks `{needle}`");
    }
    for f in ["quality.svg", "solve_time.svg", "profile.svg", "timing.csv"] {
        assert!(one.join(f).is_file(), "{f} missing");
    }
    // The mission view: the first scenario's first seed flown again by every
    // solver, covariance over time with a legend naming each, and two solvers'
    // paths side by side.
    assert!(report.contains("## Mission view"), "{report}");
    assert!(
        report.contains("Scenario `tiny`, seed index 0 (`seeds.master = 0`)"),
        "{report}"
    );
    let cov = fs::read_to_string(one.join("covariance_time.svg")).unwrap();
    for name in ["centroid", "greedy"] {
        assert!(
            cov.contains(&format!("\n{name}\n</text>")),
            "covariance_time.svg has no `{name}`"
        );
    }
    let paths = fs::read_to_string(one.join("paths.svg")).unwrap();
    assert!(paths.contains("solver greedy: full mission"), "paths.svg");
    assert!(paths.contains("solver centroid: full mission"), "paths.svg");
    // Seeds run apart and merged give the same rows.
    let (p, q, m) = (
        dir.path().join("p"),
        dir.path().join("q"),
        dir.path().join("m"),
    );
    compare_seeds(&sc, &p, "0..2");
    compare_seeds(&sc, &q, "2..3");
    let o = castaway(&["merge", s(&p), s(&q), "--out", s(&m)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_files(&one, &m, &["runs.csv", "manifest.json"]);
    // A reference that is not compared, and a bad seed range, are input errors.
    let o = castaway(&[
        "compare",
        "--scenarios",
        s(&sc),
        "--solvers",
        "greedy",
        "--reference",
        "bnb",
        "--out",
        s(&dir.path().join("x")),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let o = castaway(&[
        "compare",
        "--scenarios",
        s(&sc),
        "--solvers",
        "greedy",
        "--seeds",
        "5..2",
        "--out",
        s(&dir.path().join("x")),
    ]);
    assert_eq!(o.status.code(), Some(2));
}

/// Rows made by another build (another code fingerprint) are never resumed or
/// merged: the command refuses with exit 2 naming the field, and `--rerun`
/// recomputes them to the very rows of the current build.
#[test]
fn a_tampered_code_fingerprint_makes_resume_and_merge_refuse() {
    let (dir, exp) = fixture(EXPERIMENT);
    let a = dir.path().join("a");
    let part = ["--castaways", "3", "--agents", "1"];
    sweep(&exp, &a, &part);
    let runs = fs::read(a.join("runs.csv")).unwrap();
    let manifest = fs::read_to_string(a.join("manifest.json")).unwrap();
    let hash = castaway::fingerprint::CODE_HASH;
    assert!(
        manifest.contains(hash),
        "the manifest records the fingerprint"
    );
    fs::write(
        a.join("manifest.json"),
        manifest.replace(hash, "0123456789abcdef"),
    )
    .unwrap();
    let mut args = vec!["sweep", s(&exp), "--out", s(&a)];
    args.extend(part);
    let o = castaway(&args);
    assert_eq!(o.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("code fingerprint") && stderr.contains("--rerun"),
        "{stderr}"
    );
    // Merge with an untampered copy refuses too, naming the field.
    let b = dir.path().join("b");
    sweep(&exp, &b, &part);
    let o = castaway(&["merge", s(&b), s(&a), "--out", s(&dir.path().join("m"))]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("code fingerprint"));
    // --rerun discards the foreign rows and makes the same rows again.
    let mut rerun = part.to_vec();
    rerun.push("--rerun");
    assert_eq!(count_after(&sweep(&exp, &a, &rerun), "ran"), 3);
    assert_eq!(fs::read(a.join("runs.csv")).unwrap(), runs);
}

#[test]
fn a_filtered_sweep_reports_only_the_cells_it_selected() {
    let (dir, exp) = fixture(EXPERIMENT);
    let a = dir.path().join("a");
    let out = sweep(
        &exp,
        &a,
        &["--castaways", "3", "--agents", "1,2", "--seeds", "0..2"],
    );
    assert_eq!(count_after(&out, "ran"), 4);
    let report = fs::read_to_string(a.join("report.md")).unwrap();
    assert!(report.contains("Missions present: **4 of 4**"), "{report}");
    assert!(
        report.contains("**Filtered**: this invocation selected `--castaways 3 --agents 1,2 --seeds 0..2` of the grid"),
        "{report}"
    );
    assert!(
        report.contains(
            "4 of 4 missions present. Filtered by `--castaways 3 --agents 1,2 --seeds 0..2`"
        ),
        "{report}"
    );
    // The tables hold the selected cells only: C = 3, N = 1 and 2.
    assert!(report.contains("| N | C = 3 |\n"), "{report}");
    assert!(!report.contains("C = 4 |"), "{report}");
    assert!(report.contains("(n=2)"), "{report}");
    assert!(!report.contains("(n=0)"), "{report}");

    // More missions in the folder, a narrower filter: still only the selection.
    let out = sweep(
        &exp,
        &a,
        &["--castaways", "4", "--agents", "3", "--seeds", "2"],
    );
    assert_eq!(count_after(&out, "ran"), 1);
    let report = fs::read_to_string(a.join("report.md")).unwrap();
    assert!(report.contains("Missions present: **1 of 1**"), "{report}");
    assert!(
        report.contains("the folder holds 5 missions in all"),
        "{report}"
    );
    assert!(report.contains("| N | C = 4 |\n"), "{report}");
    assert!(report.contains("(n=1)"), "{report}");
    assert!(!report.contains("(n=0)"), "{report}");

    // A shard is a filter too.
    let b = dir.path().join("b");
    sweep(&exp, &b, &["--shard", "1/3"]);
    let report = fs::read_to_string(b.join("report.md")).unwrap();
    assert!(report.contains("Missions present: **6 of 6**"), "{report}");
    assert!(report.contains("`--shard 1/3`"), "{report}");

    // Without filters the whole grid, and no filter named.
    sweep(&exp, &a, &[]);
    let report = fs::read_to_string(a.join("report.md")).unwrap();
    assert!(
        report.contains("Missions present: **18 of 18**"),
        "{report}"
    );
    assert!(!report.contains("Filtered"), "{report}");
    assert!(report.contains("| N | C = 3 | C = 4 |\n"), "{report}");
}
