//! The same scenario, solver and seed give byte-identical output files.

use std::process::Command;

fn run(out: &std::path::Path, solver: &str) {
    let status = Command::new(env!("CARGO_BIN_EXE_castaway"))
        .args([
            "run",
            "scenarios/three-drones-five-castaways.toml",
            "--steps",
            "60",
            "--seed",
            "5",
            "--solver",
            solver,
            "--out",
        ])
        .arg(out)
        .status()
        .unwrap();
    assert!(status.success());
}

/// solves.csv without its wall- and CPU-time columns, the non-deterministic figures.
fn solves_without_wall_time(path: &std::path::Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let headers = r.headers().unwrap().clone();
    let wall = headers.iter().position(|h| h == "wall_us").unwrap();
    let cpu = headers.iter().position(|h| h == "cpu_us").unwrap();
    r.records()
        .map(|rec| {
            rec.unwrap()
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != wall && *i != cpu)
                .map(|(_, s)| s.to_string())
                .collect()
        })
        .collect()
}

#[test]
fn same_seed_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    for solver in ["exhaustive", "greedy"] {
        let a = dir.path().join(format!("{solver}-a"));
        let b = dir.path().join(format!("{solver}-b"));
        run(&a, solver);
        run(&b, solver);
        // index.html embeds the SVG plots, so it covers them too.
        for f in [
            "agents.csv",
            "targets.csv",
            "measurements.csv",
            "plans.csv",
            "index.html",
        ] {
            let x = std::fs::read(a.join(f)).unwrap();
            let y = std::fs::read(b.join(f)).unwrap();
            assert!(!x.is_empty());
            assert!(x == y, "{solver}: {f} differs between identical runs");
        }
        assert_eq!(
            solves_without_wall_time(&a.join("solves.csv")),
            solves_without_wall_time(&b.join("solves.csv"))
        );
    }
}

#[test]
fn a_different_seed_changes_the_mission() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a");
    run(&a, "greedy");
    let b = dir.path().join("b");
    let status = Command::new(env!("CARGO_BIN_EXE_castaway"))
        .args([
            "run",
            "scenarios/three-drones-five-castaways.toml",
            "--steps",
            "60",
            "--seed",
            "6",
            "--solver",
            "greedy",
            "--out",
        ])
        .arg(&b)
        .status()
        .unwrap();
    assert!(status.success());
    assert_ne!(
        std::fs::read(a.join("targets.csv")).unwrap(),
        std::fs::read(b.join("targets.csv")).unwrap()
    );
}

#[test]
fn run_writes_every_file_with_the_documented_columns() {
    let dir = tempfile::tempdir().unwrap();
    run(dir.path(), "greedy");
    let header = |f: &str| {
        std::fs::read_to_string(dir.path().join(f))
            .unwrap()
            .lines()
            .next()
            .unwrap()
            .to_string()
    };
    assert!(header("agents.csv").starts_with("step,agent,x,y,z,vx,vy,vz,ux,uy,uz,cluster"));
    assert!(header("targets.csv").starts_with(
        "step,target,x_true,y_true,z_true,x_est,y_est,vx_est,vy_est,p_xx,p_xy,p_yy,trace_p,detections"
    ));
    assert!(header("measurements.csv").starts_with("step,agent,target,y_x,y_y,sigma"));
    let solves = header("solves.csv");
    for col in [
        "step",
        "agent",
        "solver",
        "status",
        "wall_us",
        "cpu_us",
        "nodes",
        "objective",
        "fallback",
    ] {
        assert!(
            solves.split(',').any(|c| c == col),
            "solves.csv lacks {col}"
        );
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    // The resolved scenario carries the generated starts, so it reproduces the run alone.
    assert_eq!(
        summary["scenario"]["fleet"]["starts"]
            .as_array()
            .unwrap()
            .len(),
        3
    );
    assert_eq!(
        summary["scenario"]["castaways"]["positions"]
            .as_array()
            .unwrap()
            .len(),
        5
    );
    assert_eq!(summary["seed"], 5);
    for key in [
        "avg_trace",
        "avg_trace_pos",
        "rmse",
        "nees_pos",
        "min_separation",
        "riccati_floor",
        "floor_ratio",
        "median_trace",
        "median_trace_pos",
        "median_error",
        "lost_final",
        "lost_fraction",
        "reacquisitions",
        "gospa",
        "gospa_median",
    ] {
        assert!(summary["metrics"][key].is_number(), "metrics.{key}");
    }
    assert_eq!(
        summary["metrics"]["gospa_per_step"]
            .as_array()
            .unwrap()
            .len(),
        summary["metrics"]["steps"].as_u64().unwrap() as usize
    );
    assert!(summary["metrics"]["lost_final_targets"].is_array());
    assert!(summary["metrics"]["solve_time_us"]["p95"].is_number());
    // Thread CPU time of the solves (Linux has a thread clock: never empty here).
    let cpu = &summary["metrics"]["solve_cpu_us"];
    assert!(cpu["count"].as_u64().unwrap() > 0);
    assert!(cpu["median"].as_f64().unwrap() > 0.0);
    for f in ["mission.svg", "altitude.svg", "covariance.svg"] {
        assert!(dir.path().join(f).exists(), "{f}");
    }
}

/// `bnb` and `exhaustive` return the same plan on every problem (the problem
/// orders ties; `tests/exact_backends.rs`), so they fly the same missions: every
/// state, estimate and measurement agrees, and so do the planned objectives.
#[test]
fn bnb_flies_the_missions_exhaustive_flies() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("exhaustive"), dir.path().join("bnb"));
    run(&a, "exhaustive");
    run(&b, "bnb");
    for f in ["agents.csv", "targets.csv", "measurements.csv", "plans.csv"] {
        let x = std::fs::read(a.join(f)).unwrap();
        let y = std::fs::read(b.join(f)).unwrap();
        assert!(!x.is_empty());
        assert!(x == y, "{f} differs between exhaustive and bnb");
    }
    let column = |path: &std::path::Path, name: &str| -> Vec<String> {
        let mut r = csv::Reader::from_path(path).unwrap();
        let i = r.headers().unwrap().iter().position(|h| h == name).unwrap();
        r.records().map(|rec| rec.unwrap()[i].to_string()).collect()
    };
    for name in ["objective", "status", "fallback", "applied_objective"] {
        let (x, y) = (
            column(&a.join("solves.csv"), name),
            column(&b.join("solves.csv"), name),
        );
        assert_eq!(x.len(), 180);
        assert_eq!(x, y, "solves.csv column {name}");
    }
}

/// `summary.json` without its timing figures (`solve_time_us`, `solve_cpu_us`
/// and the deadline misses they decide), which differ between runs.
fn summary_without_times(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let m = v["metrics"].as_object_mut().unwrap();
    m.retain(|k, _| !k.contains("time") && !k.contains("cpu") && !k.contains("deadline"));
    v
}

#[test]
fn summary_only_writes_the_same_summary_and_nothing_else() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full");
    run(&full, "greedy");
    let only = dir.path().join("only");
    let status = Command::new(env!("CARGO_BIN_EXE_castaway"))
        .args([
            "run",
            "scenarios/three-drones-five-castaways.toml",
            "--steps",
            "60",
            "--seed",
            "5",
            "--solver",
            "greedy",
            "--summary-only",
            "--out",
        ])
        .arg(&only)
        .status()
        .unwrap();
    assert!(status.success());
    let names: Vec<String> = std::fs::read_dir(&only)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["summary.json"]);
    assert_eq!(
        summary_without_times(&full.join("summary.json")),
        summary_without_times(&only.join("summary.json"))
    );
}
