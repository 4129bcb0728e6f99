//! Bad scenario input is refused before anything runs, with a message naming the
//! file, the field and the allowed range, and exit code 2.

use std::path::{Path, PathBuf};
use std::process::Command;

use castaway::scenario::{Scenario, ScenarioError};

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Loads `text` as a scenario file and returns the error message.
fn error_of(text: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "bad.toml", text);
    match Scenario::load(&p) {
        Ok(_) => panic!("scenario was accepted:\n{text}"),
        Err(e) => {
            let msg = e.to_string();
            assert!(
                msg.contains("bad.toml"),
                "message does not name the file: {msg}"
            );
            msg
        }
    }
}

#[test]
fn impossible_values_name_the_field_and_range() {
    let cases: &[(&str, &str, &str)] = &[
        ("[time]\nsteps = -5", "time.steps", "1..="),
        ("[detection]\np_min = 0.0", "detection.p_min", "(0, 1]"),
        ("[detection]\np_min = 1.5", "detection.p_min", "(0, 1]"),
        (
            "[detection]\nalpha1 = 100.0\nalpha2 = 50.0",
            "detection.alpha2",
            "α1 < α2",
        ),
        (
            "[detection]\nalpha1 = 60.0\nalpha2 = 60.0",
            "detection.alpha2",
            "α1 < α2",
        ),
        ("[planning]\nhorizon = 0", "planning.horizon", "1..=12"),
        ("[estimator]\nrw_std = 0.0", "estimator.rw_std", "(0, 1000]"),
        (
            "[estimator]\nvelocity_tau = -1.0",
            "estimator.velocity_tau",
            "(0, 1000000]",
        ),
        (
            "[estimator]\nvelocity_std = nan",
            "estimator.velocity_std",
            "finite",
        ),
        ("[fleet]\ncount = 0", "fleet.count", "1..=100"),
        (
            "[fleet]\ncount = 1\nstarts = [[0.0, 0.0, 10.0]]",
            "fleet.starts[0]",
            "uav.min_altitude",
        ),
        ("[time]\ndt = nan", "time.dt", "not a finite number"),
        ("[time]\ndt = inf", "time.dt", "(0, 3600]"),
        (
            "[castaways]\npositions = [[1.0, inf]]",
            "castaways.positions[0]",
            "finite",
        ),
        (
            "[estimator]\naccel_std = -1.0",
            "estimator.accel_std",
            "[0, 1000]",
        ),
    ];
    for (text, field, range) in cases {
        let msg = error_of(text);
        assert!(
            msg.contains(&format!("`{field}`")),
            "{text}: message lacks the field `{field}`: {msg}"
        );
        assert!(
            msg.contains(range),
            "{text}: message lacks the range {range}: {msg}"
        );
    }
}

#[test]
fn unknown_fields_and_parse_errors_are_refused() {
    let msg = error_of("[fleet]\ncuont = 3");
    assert!(msg.contains("cuont"), "{msg}");
    let msg = error_of("[time]\nsteps = \"many\"");
    assert!(msg.contains("steps"), "{msg}");
    let msg = error_of("this is not toml");
    assert!(!msg.is_empty());
}

#[test]
fn missing_files_are_named() {
    let err = Scenario::load(Path::new("no/such/scenario.toml")).unwrap_err();
    assert!(matches!(err, ScenarioError::Io { .. }));
    assert!(err.to_string().contains("no/such/scenario.toml"));
    let msg = error_of("[castaways]\nreplay = \"missing.csv\"");
    assert!(
        msg.contains("castaways.replay") && msg.contains("missing.csv"),
        "{msg}"
    );
}

#[test]
fn replay_with_missing_steps_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut csv = String::from("step,target,x,y\n");
    for step in 0..=10 {
        if step != 7 {
            csv.push_str(&format!("{step},0,1.0,2.0\n"));
        }
        csv.push_str(&format!("{step},1,3.0,4.0\n"));
    }
    write(dir.path(), "tracks.csv", &csv);
    let p = write(
        dir.path(),
        "bad.toml",
        "[time]\nsteps = 10\n[castaways]\nreplay = \"tracks.csv\"\n",
    );
    let msg = Scenario::load(&p).unwrap_err().to_string();
    assert!(msg.contains("castaways.replay"), "{msg}");
    assert!(msg.contains("target 0 has no row for step 7"), "{msg}");
    // A non-finite coordinate is refused too.
    write(dir.path(), "tracks.csv", "step,target,x,y\n0,0,NaN,1.0\n");
    let p = write(
        dir.path(),
        "bad2.toml",
        "[time]\nsteps = 1\n[castaways]\nreplay = \"tracks.csv\"\n",
    );
    let msg = Scenario::load(&p).unwrap_err().to_string();
    assert!(msg.contains("finite"), "{msg}");
}

#[test]
fn the_binary_exits_2_on_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "bad.toml", "[planning]\nhorizon = 0\n");
    for sub in ["check", "run"] {
        let out = Command::new(env!("CARGO_BIN_EXE_castaway"))
            .arg(sub)
            .arg(&p)
            .args(if sub == "run" {
                vec![
                    "--out".to_string(),
                    dir.path().join("o").display().to_string(),
                ]
            } else {
                vec![]
            })
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{sub}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.contains("planning.horizon") && stderr.contains("bad.toml"),
            "{stderr}"
        );
    }
    let out = Command::new(env!("CARGO_BIN_EXE_castaway"))
        .args([
            "run",
            "scenarios/calm-sea.toml",
            "--solver",
            "no-such-solver",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn every_library_scenario_is_valid() {
    let mut n = 0;
    for entry in std::fs::read_dir("scenarios").unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml") {
            Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 8, "only {n} scenarios");
}

/// A backend whose cargo feature is off is refused before any work, exit 2,
/// naming the feature, by every command that takes solvers.
#[cfg(not(all(feature = "cbc", feature = "highs")))]
#[test]
fn a_backend_not_compiled_in_is_refused_before_any_work() {
    let (name, feature) = if cfg!(feature = "cbc") {
        ("milp-highs", "highs")
    } else {
        ("milp-cbc", "cbc")
    };
    let dir = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out_dir = dir.path().join("out");
    let o = out_dir.to_str().unwrap();
    let runs: Vec<Vec<&str>> = vec![
        vec![
            "run",
            "scenarios/calm-sea.toml",
            "--solver",
            name,
            "--out",
            o,
        ],
        vec![
            "solve",
            "--instances",
            "scenarios/instances",
            "--solvers",
            name,
            "--out",
            o,
        ],
        vec![
            "compare",
            "--scenarios",
            "scenarios/calm-sea.toml",
            "--solvers",
            name,
            "--seeds",
            "1",
            "--out",
            o,
        ],
    ];
    for args in runs {
        let out = Command::new(env!("CARGO_BIN_EXE_castaway"))
            .current_dir(root)
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(&format!("--features {feature}")),
            "{args:?}: {err}"
        );
        assert!(!out_dir.exists(), "{args:?} left {}", out_dir.display());
    }
}
