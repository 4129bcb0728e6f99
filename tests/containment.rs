//! Nothing one planner does can take down a run (`crate::verdict`): the
//! `chaos` backend (`solvers/chaos.toml`) panics, errs, returns NaN controls,
//! a short plan and a false optimality claim at chosen solves, planted in
//! `run`, `compare`, `sweep` and `solve`. Every fault ends as a recorded
//! status with its reason, the fallback flies, the command completes, and
//! every other row is the row a run without the faulty planner writes.

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;
use std::process::{Command, Output};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn castaway(args: &[&str]) -> Output {
    let o = Command::new(env!("CARGO_BIN_EXE_castaway"))
        .current_dir(root())
        .args(args)
        .output()
        .expect("the castaway binary runs");
    assert!(
        o.status.success(),
        "castaway {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// The rows of a CSV file as maps from column to cell.
fn rows(path: &Path) -> Vec<BTreeMap<String, String>> {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = r.headers().unwrap().clone();
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            header
                .iter()
                .zip(rec.iter())
                .map(|(h, c)| (h.to_string(), c.to_string()))
                .collect()
        })
        .collect()
}

/// The data lines of a CSV file whose first column is `first`.
fn lines_with(path: &Path, column: usize, value: &str) -> Vec<String> {
    fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .filter(|l| l.split(',').nth(column) == Some(value))
        .map(str::to_string)
        .collect()
}

#[test]
fn a_mission_flown_by_a_misbehaving_planner_records_every_fault_and_completes() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let o = castaway(&[
        "run",
        "scenarios/paper-showcase-robust.toml",
        "--solver",
        "chaos",
        "--steps",
        "60",
        "--out",
        out.to_str().unwrap(),
    ]);
    // A planted panic is contained silently: the row tells it.
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!stderr.contains("panicked at"), "{stderr}");
    let solves = rows(&out.join("solves.csv"));
    assert_eq!(solves.len(), 2 * 60, "one row per drone and step");
    let count = |status: &str, needle: &str| {
        solves
            .iter()
            .filter(|r| {
                r["status"] == status
                    && (r["error"].contains(needle) || r["violation"].contains(needle))
            })
            .count()
    };
    assert!(count("failed", "panicked: chaos: planted panic") > 0);
    assert!(count("failed", "planted error") > 0);
    assert!(
        count("heuristic_infeasible", "NotFinite@1") > 0,
        "NaN controls"
    );
    assert!(
        count("heuristic_infeasible", "PlanLength@") > 0,
        "a short plan"
    );
    assert!(count("claimed_optimal_infeasible", "Acceleration@1") > 0);
    for r in &solves {
        let accepted = matches!(r["status"].as_str(), "heuristic" | "optimal" | "time_limit");
        assert_eq!(
            r["fallback"] == "none",
            accepted,
            "the fallback flies exactly when the plan is not accepted: {r:?}"
        );
    }
    // The mission ran to its end.
    let agents = rows(&out.join("agents.csv"));
    assert!(agents.iter().any(|r| r["step"] == "60"));
}

#[test]
fn a_misbehaving_planner_in_a_comparison_leaves_every_other_row_as_it_is() {
    let tmp = tempfile::tempdir().unwrap();
    let both = tmp.path().join("both");
    let alone = tmp.path().join("alone");
    let common = [
        "--scenarios",
        "scenarios/paper-showcase-robust.toml",
        "--seeds",
        "1..=2",
        "--steps",
        "40",
        "--jobs",
        "2",
    ];
    let mut args = vec!["compare", "--solvers", "greedy,chaos", "--out"];
    args.push(both.to_str().unwrap());
    args.extend(common);
    castaway(&args);
    let mut args = vec!["compare", "--solvers", "greedy", "--out"];
    args.push(alone.to_str().unwrap());
    args.extend(common);
    castaway(&args);
    let greedy_both = lines_with(&both.join("runs.csv"), 1, "greedy");
    assert_eq!(greedy_both.len(), 2);
    assert_eq!(
        greedy_both,
        lines_with(&alone.join("runs.csv"), 1, "greedy")
    );
    let chaos = rows(&both.join("runs.csv"));
    let chaos: Vec<_> = chaos.iter().filter(|r| r["solver"] == "chaos").collect();
    assert_eq!(chaos.len(), 2, "both chaos missions landed");
    for r in chaos {
        assert!(r["statuses"].contains("failed:"), "{r:?}");
        assert!(r["fallbacks"].parse::<u64>().unwrap() > 0);
    }
}

#[test]
fn a_misbehaving_planner_in_a_sweep_lands_every_mission() {
    let tmp = tempfile::tempdir().unwrap();
    let experiment = tmp.path().join("chaos.toml");
    fs::write(
        &experiment,
        format!(
            "name = \"chaos-sweep\"\nscenario = \"{}\"\nsolver = \"chaos\"\nmaster_seed = 7\nseeds = 2\nsteps = 30\n\n[grid]\ncastaways = [3]\nagents = [1, 2]\n",
            root().join("experiments/paper-base.toml").display()
        ),
    )
    .unwrap();
    let out = tmp.path().join("sweep");
    castaway(&[
        "sweep",
        experiment.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let runs = rows(&out.join("runs.csv"));
    assert_eq!(runs.len(), 2 * 2, "2 cells × 2 seeds");
    assert!(runs.iter().all(|r| r["steps"] == "30"));
    assert!(runs.iter().any(|r| r["statuses"].contains("failed:")));
    assert!(out.join("report.md").is_file());
}

#[test]
fn a_misbehaving_planner_on_frozen_instances_gets_its_own_rows_only() {
    let tmp = tempfile::tempdir().unwrap();
    let both = tmp.path().join("both");
    let alone = tmp.path().join("alone");
    for (solvers, out) in [("bnb,chaos", &both), ("bnb", &alone)] {
        castaway(&[
            "solve",
            "--instances",
            "scenarios/instances",
            "--horizon",
            "3",
            "--solvers",
            solvers,
            "--repeats",
            "1",
            "--out",
            out.to_str().unwrap(),
        ]);
    }
    let deterministic = |r: &BTreeMap<String, String>| {
        let mut r = r.clone();
        for timing in ["wall_us", "cold_us", "settings"] {
            r.remove(timing);
        }
        r
    };
    let both_rows = rows(&both.join("instances.csv"));
    let bnb_both: Vec<_> = both_rows
        .iter()
        .filter(|r| r["solver"] == "bnb")
        .map(deterministic)
        .collect();
    let bnb_alone: Vec<_> = rows(&alone.join("instances.csv"))
        .iter()
        .map(deterministic)
        .collect();
    assert_eq!(bnb_both.len(), 136);
    assert_eq!(bnb_both, bnb_alone);
    let chaos: Vec<_> = both_rows
        .iter()
        .filter(|r| r["solver"] == "chaos")
        .collect();
    assert_eq!(chaos.len(), 136, "a chaos row per instance");
    assert!(chaos
        .iter()
        .any(|r| r["status"] == "failed" && r["error"].contains("panicked")));
    assert!(chaos.iter().any(|r| r["status"] == "heuristic"));
}
