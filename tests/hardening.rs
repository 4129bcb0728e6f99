//! Issue 11, "lose nothing, panic on nothing": a table of bad inputs over every
//! input kind (scenario fields, replay CSVs, instance JSON, experiment and
//! solver files, command-line flags), each run through the `castaway` binary
//! and required to exit 2 with a message naming the file (or flag) and the
//! field, leaving nothing behind; plus concurrent writers, kill-and-resume of
//! a sweep and a solve, and the atomic replacement of a `run` folder.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

const BIN: &str = env!("CARGO_BIN_EXE_castaway");

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn castaway(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(dir)
        .env("NO_COLOR", "1")
        .stdin(Stdio::null())
        .output()
        .expect("run castaway")
}

/// Every file under `dir` (relative paths), sorted.
fn tree(dir: &Path) -> Vec<String> {
    fn walk(base: &Path, dir: &Path, out: &mut Vec<String>) {
        if let Ok(entries) = std::fs::read_dir(dir) {
            for e in entries.flatten() {
                let p = e.path();
                out.push(p.strip_prefix(base).unwrap().display().to_string());
                if p.is_dir() {
                    walk(base, &p, out);
                }
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out.sort();
    out
}

/// One bad input: files to write into a fresh folder, the command line, and
/// what the message must name.
struct Case {
    label: String,
    files: Vec<(String, String)>,
    args: Vec<String>,
    /// Substrings the message must contain: the file (or flag) and the field.
    names: Vec<String>,
}

fn case(
    label: impl Into<String>,
    files: Vec<(&str, String)>,
    args: &[&str],
    names: &[&str],
) -> Case {
    Case {
        label: label.into(),
        files: files.into_iter().map(|(n, t)| (n.to_string(), t)).collect(),
        args: args.iter().map(|s| s.to_string()).collect(),
        names: names.iter().map(|s| s.to_string()).collect(),
    }
}

/// Runs a case: exit 2, the names in the message, no panic, and the folder
/// holds exactly the files the case wrote (no output folder, no temporaries,
/// no lock file).
fn check(c: &Case) -> Result<(), String> {
    let dir = tempfile::tempdir().unwrap();
    for (name, text) in &c.files {
        let p = dir.path().join(name);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, text).unwrap();
    }
    let before = tree(dir.path());
    let args: Vec<&str> = c.args.iter().map(|s| s.as_str()).collect();
    let out = castaway(dir.path(), &args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    let mut problems = Vec::new();
    if out.status.code() != Some(2) {
        problems.push(format!("exit code {:?}, not 2", out.status.code()));
    }
    if err.contains("panicked") {
        problems.push("panicked".into());
    }
    for n in &c.names {
        if !err.contains(n.as_str()) {
            problems.push(format!("message does not name `{n}`"));
        }
    }
    let after = tree(dir.path());
    if after != before {
        let left: Vec<&String> = after.iter().filter(|p| !before.contains(p)).collect();
        problems.push(format!("left behind {left:?}"));
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{}: {}\n  stderr: {}",
            c.label,
            problems.join("; "),
            err.trim()
        ))
    }
}

/// Numeric scenario fields with their TOML table, key and whether they are integers.
const SCENARIO_FIELDS: &[(&str, &str, bool)] = &[
    ("time", "dt", false),
    ("time", "steps", true),
    ("sea", "depth", false),
    ("sea", "gravity", false),
    ("sea", "drift_noise_std", false),
    ("castaways", "count", true),
    ("castaways", "spread", false),
    ("fleet", "count", true),
    ("fleet", "placement_radius", false),
    ("uav", "mass", false),
    ("uav", "drag", false),
    ("uav", "max_speed_xy", false),
    ("uav", "max_accel", false),
    ("uav", "min_altitude", false),
    ("uav", "max_altitude", false),
    ("camera", "fov_x_deg", false),
    ("detection", "p_min", false),
    ("detection", "zeta", false),
    ("estimator", "accel_std", false),
    ("clustering", "distance", false),
    ("planning", "horizon", true),
    ("planning", "collision_distance", false),
    ("planning", "noise_scale", false),
];

fn scenario_cases() -> Vec<Case> {
    let mut cases = Vec::new();
    for &(table, key, integer) in SCENARIO_FIELDS {
        let values: &[&str] = if integer {
            &["-1", "9223372036854775807", "\"many\"", "2.5"]
        } else {
            &["nan", "inf", "-1e300", "\"far\""]
        };
        for v in values {
            // Through `run`, which would write an output folder (short
            // missions, unless the field under test is the length).
            let text = if table == "time" {
                let steps = if key == "steps" { "" } else { "steps = 2\n" };
                format!("[{table}]\n{steps}{key} = {v}\n")
            } else {
                format!("[time]\nsteps = 2\n[{table}]\n{key} = {v}\n")
            };
            cases.push(case(
                format!("scenario {table}.{key} = {v}"),
                vec![("bad.toml", text)],
                &["run", "bad.toml", "--out", "out/run"],
                &["bad.toml", key],
            ));
        }
    }
    cases
}

fn replay_case(label: &str, csv: String, steps: usize, names: &[&str]) -> Case {
    case(
        format!("replay: {label}"),
        vec![
            (
                "replayed.toml",
                format!("[time]\nsteps = {steps}\n[castaways]\nreplay = \"tracks.csv\"\n"),
            ),
            ("tracks.csv", csv),
        ],
        &["run", "replayed.toml", "--out", "out/run"],
        &[&["replayed.toml", "castaways.replay", "tracks.csv"], names].concat(),
    )
}

fn tracks(targets: usize, steps: usize) -> String {
    let mut s = String::from("step,target,x,y\n");
    for step in 0..=steps {
        for t in 0..targets {
            s.push_str(&format!("{step},{t},{}.0,1.0\n", t * 5));
        }
    }
    s
}

fn replay_cases() -> Vec<Case> {
    let one = |id: &str| format!("step,target,x,y\n0,{id},1.0,2.0\n1,{id},1.0,2.0\n");
    vec![
        replay_case(
            "target id u64::MAX",
            one("18446744073709551615"),
            1,
            &["target"],
        ),
        replay_case("target id 1e8", one("100000000"), 1, &["0..=9999"]),
        replay_case("15000 targets", tracks(15000, 1), 1, &["1..=10000"]),
        replay_case("negative target", one("-1"), 1, &["target"]),
        replay_case(
            "NaN coordinate",
            "step,target,x,y\n0,0,NaN,1\n1,0,1,1\n".into(),
            1,
            &["finite"],
        ),
        replay_case(
            "inf coordinate",
            "step,target,x,y\n0,0,1,inf\n1,0,1,1\n".into(),
            1,
            &["finite"],
        ),
        replay_case(
            "missing step",
            tracks(2, 3).replace("2,1,5.0,1.0\n", ""),
            3,
            &["step 2"],
        ),
        replay_case("too few steps", tracks(2, 5), 50, &["no row for step 6"]),
        replay_case("bad header", "a,b,c,d\n0,0,1,1\n".into(), 1, &["header"]),
        replay_case("empty", "step,target,x,y\n".into(), 1, &["no rows"]),
        replay_case(
            "step is text",
            "step,target,x,y\nzero,0,1,1\n".into(),
            1,
            &["step"],
        ),
        replay_case(
            "duplicate",
            "step,target,x,y\n0,0,1,1\n0,0,1,1\n1,0,1,1\n".into(),
            1,
            &["duplicate"],
        ),
    ]
}

/// A library instance with `edit` applied to its JSON.
fn instance_case(label: &str, edit: impl Fn(&mut serde_json::Value), names: &[&str]) -> Case {
    let path = repo().join("scenarios/instances/k3-c01-n01-dense-t0000-a00.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    edit(&mut v);
    let solvers = repo().join("solvers").display().to_string();
    case(
        format!("instance: {label}"),
        vec![("inst/bad.json", serde_json::to_string_pretty(&v).unwrap())],
        &[
            "solve",
            "--instances",
            "inst",
            "--solvers",
            "greedy",
            "--solvers-dir",
            &solvers,
            "--out",
            "out/solve",
        ],
        &[&["bad.json"], names].concat(),
    )
}

fn instance_cases() -> Vec<Case> {
    use serde_json::json;
    let set = |path: &'static [&'static str], value: serde_json::Value| {
        move |v: &mut serde_json::Value| {
            let mut cur = v;
            for p in &path[..path.len() - 1] {
                cur = cur.get_mut(*p).unwrap();
            }
            cur[path[path.len() - 1]] = value.clone();
        }
    };
    vec![
        instance_case(
            "uav.dt = -1",
            set(&["problem", "uav", "dt"], json!(-1.0)),
            &["problem.uav.dt"],
        ),
        instance_case(
            "uav.mass = 0",
            set(&["problem", "uav", "mass"], json!(0.0)),
            &["problem.uav.mass"],
        ),
        instance_case(
            "min above max altitude",
            set(&["problem", "uav", "min_altitude"], json!(500.0)),
            &["problem.uav.max_altitude"],
        ),
        instance_case(
            "uav.drag = 2",
            set(&["problem", "uav", "drag"], json!(2.0)),
            &["problem.uav.drag"],
        ),
        instance_case(
            "uav.max_accel = 1e300",
            set(&["problem", "uav", "max_accel"], json!(1e300)),
            &["problem.uav.max_accel"],
        ),
        instance_case(
            "horizon = 50",
            set(&["problem", "horizon"], json!(50)),
            &["problem.horizon", "1..=12"],
        ),
        instance_case(
            "horizon = 0",
            set(&["problem", "horizon"], json!(0)),
            &["problem.horizon"],
        ),
        instance_case(
            "horizon = -3",
            set(&["problem", "horizon"], json!(-3)),
            &["problem.horizon"],
        ),
        instance_case(
            "sensor.p_min = 2",
            set(&["problem", "sensor", "p_min"], json!(2.0)),
            &["problem.sensor.p_min"],
        ),
        instance_case(
            "sensor.zeta = 0",
            set(&["problem", "sensor", "zeta"], json!(0.0)),
            &["problem.sensor.zeta"],
        ),
        instance_case(
            "noise_scale = -1",
            set(&["problem", "noise_scale"], json!(-1.0)),
            &["problem.noise_scale"],
        ),
        instance_case(
            "collision_distance = 1e9",
            set(&["problem", "collision_distance"], json!(1e9)),
            &["problem.collision_distance"],
        ),
        instance_case(
            "kalman.dt = 0",
            set(&["problem", "kalman", "dt"], json!(0.0)),
            &["problem.kalman.dt"],
        ),
        instance_case(
            "uav.mass is text",
            set(&["problem", "uav", "mass"], json!("heavy")),
            &["problem.uav"],
        ),
        instance_case(
            "agent = 1e6",
            set(&["problem", "agent"], json!(1_000_000)),
            &["problem.agent"],
        ),
        instance_case(
            "state far outside",
            set(
                &["problem", "state"],
                json!([1e12, 0.0, 30.0, 0.0, 0.0, 0.0]),
            ),
            &["problem.state"],
        ),
        instance_case(
            "target id huge",
            |v| v["problem"]["targets"][0]["target"] = json!(u64::MAX),
            &["problem.targets[0].target"],
        ),
        instance_case(
            "negative variance",
            |v| v["problem"]["targets"][0]["cov"][0][0] = json!(-4.0),
            &["problem.targets[0].cov[0][0]"],
        ),
        instance_case(
            "schema version 99",
            set(&["schema_version"], json!(99)),
            &["schema_version"],
        ),
    ]
}

fn experiment_case(label: &str, body: &str, names: &[&str]) -> Case {
    let base = repo().join("experiments/paper-base.toml");
    let solvers = repo().join("solvers").display().to_string();
    case(
        format!("experiment: {label}"),
        vec![(
            "exp.toml",
            format!(
                "name = \"e\"\nscenario = \"{}\"\nsolver = \"greedy\"\n{}{body}",
                base.display(),
                if body.contains("master_seed") {
                    ""
                } else {
                    "master_seed = 1\n"
                }
            ),
        )],
        &[
            "sweep",
            "exp.toml",
            "--out",
            "out/sweep",
            "--solvers-dir",
            &solvers,
        ],
        &[&["exp.toml"], names].concat(),
    )
}

fn experiment_cases() -> Vec<Case> {
    vec![
        experiment_case(
            "seeds = 0",
            "seeds = 0\n[grid]\ncastaways = [3]\nagents = [1]\n",
            &["seeds"],
        ),
        experiment_case(
            "steps = 0",
            "seeds = 1\nsteps = 0\n[grid]\ncastaways = [3]\nagents = [1]\n",
            &["steps"],
        ),
        experiment_case(
            "steps = 1e7",
            "seeds = 1\nsteps = 10000000\n[grid]\ncastaways = [3]\nagents = [1]\n",
            &["steps"],
        ),
        experiment_case(
            "seeds is text",
            "seeds = \"all\"\n[grid]\ncastaways = [3]\nagents = [1]\n",
            &["seeds"],
        ),
        experiment_case(
            "master_seed = -1",
            "seeds = 1\nmaster_seed = -1\n[grid]\ncastaways = [3]\nagents = [1]\n",
            &["master_seed"],
        ),
        experiment_case(
            "agents = 0",
            "seeds = 1\n[grid]\ncastaways = [3]\nagents = [0]\n",
            &["grid.agents"],
        ),
        experiment_case(
            "castaways = 5000",
            "seeds = 1\n[grid]\ncastaways = [5000]\nagents = [1]\n",
            &["castaways"],
        ),
    ]
}

fn solver_case(label: &str, body: &str, names: &[&str]) -> Case {
    case(
        format!("solver file: {label}"),
        vec![
            ("s.toml", format!("name = \"s\"\n{body}")),
            ("sc.toml", String::new()),
        ],
        &[
            "run", "sc.toml", "--solver", "s.toml", "--steps", "2", "--out", "out/run",
        ],
        &[&["s.toml"], names].concat(),
    )
}

fn solver_cases() -> Vec<Case> {
    vec![
        solver_case(
            "horizon = 13",
            "horizon = 13\n[backend.greedy]\n",
            &["horizon", "1..=12"],
        ),
        solver_case(
            "horizon = -1",
            "horizon = -1\n[backend.greedy]\n",
            &["horizon"],
        ),
        solver_case(
            "time limit nan",
            "time_limit_ms = nan\n[backend.greedy]\n",
            &["time_limit_ms"],
        ),
        solver_case("levels = 1", "[backend.bnb]\nlevels = 1\n", &["levels"]),
        solver_case(
            "levels = 1e6",
            "[backend.exhaustive]\nlevels = 1000000\n",
            &["levels"],
        ),
    ]
}

fn flag_cases() -> Vec<Case> {
    let scen = repo().join("scenarios/calm-sea.toml").display().to_string();
    let exp = repo()
        .join("experiments/paper-smoke.toml")
        .display()
        .to_string();
    let inst = repo().join("scenarios/instances").display().to_string();
    let solvers = repo().join("solvers").display().to_string();
    let flags = |label: &str, args: &[&str], names: &[&str]| {
        case(format!("flag: {label}"), vec![], args, names)
    };
    vec![
        flags(
            "solve --jobs 0",
            &[
                "solve",
                "--instances",
                &inst,
                "--solvers",
                "greedy",
                "--solvers-dir",
                &solvers,
                "--jobs",
                "0",
                "--out",
                "o",
            ],
            &["--jobs", "1..="],
        ),
        flags(
            "sweep --jobs 0",
            &[
                "sweep",
                &exp,
                "--jobs",
                "0",
                "--out",
                "o",
                "--solvers-dir",
                &solvers,
            ],
            &["--jobs"],
        ),
        flags(
            "compare --jobs 0",
            &[
                "compare",
                "--scenarios",
                &scen,
                "--solvers",
                "greedy",
                "--solvers-dir",
                &solvers,
                "--seeds",
                "0",
                "--jobs",
                "0",
                "--out",
                "o",
            ],
            &["--jobs"],
        ),
        flags(
            "extract --steps 0",
            &[
                "instances",
                "extract",
                "--scenarios",
                &scen,
                "--every",
                "10",
                "--steps",
                "0",
                "--out",
                "o",
                "--solvers-dir",
                &solvers,
            ],
            &["--steps", "1..=1000000"],
        ),
        flags(
            "extract --steps u64::MAX",
            &[
                "instances",
                "extract",
                "--scenarios",
                &scen,
                "--every",
                "10",
                "--steps",
                "18446744073709551615",
                "--out",
                "o",
                "--solvers-dir",
                &solvers,
            ],
            &["--steps"],
        ),
        flags(
            "extract --steps beyond the replay",
            &[
                "instances",
                "extract",
                "--scenarios",
                &repo()
                    .join("scenarios/replayed-drifters.toml")
                    .display()
                    .to_string(),
                "--every",
                "10",
                "--steps",
                "400",
                "--out",
                "o",
                "--solvers-dir",
                &solvers,
            ],
            &["castaways.replay", "step 301"],
        ),
        flags(
            "extract --every 0",
            &[
                "instances",
                "extract",
                "--scenarios",
                &scen,
                "--every",
                "0",
                "--out",
                "o",
                "--solvers-dir",
                &solvers,
            ],
            &["--every"],
        ),
        flags(
            "run --steps 0",
            &[
                "run",
                &scen,
                "--steps",
                "0",
                "--out",
                "o",
                "--solvers-dir",
                &solvers,
            ],
            &["time.steps"],
        ),
        flags(
            "truth --steps 2000000",
            &["truth", &scen, "--steps", "2000000", "--out", "o.csv"],
            &["time.steps", "1..=1000000"],
        ),
        flags(
            "compare --steps 0",
            &[
                "compare",
                "--scenarios",
                &scen,
                "--solvers",
                "greedy",
                "--solvers-dir",
                &solvers,
                "--seeds",
                "0",
                "--steps",
                "0",
                "--out",
                "o",
            ],
            &["--steps"],
        ),
        flags(
            "compare --seeds 3..3",
            &[
                "compare",
                "--scenarios",
                &scen,
                "--solvers",
                "greedy",
                "--solvers-dir",
                &solvers,
                "--seeds",
                "3..3",
                "--out",
                "o",
            ],
            &["--seeds"],
        ),
        flags(
            "sweep --shard 0/2",
            &[
                "sweep",
                &exp,
                "--shard",
                "0/2",
                "--out",
                "o",
                "--solvers-dir",
                &solvers,
            ],
            &["--shard"],
        ),
        flags(
            "solve --repeats 0",
            &[
                "solve",
                "--instances",
                &inst,
                "--solvers",
                "greedy",
                "--solvers-dir",
                &solvers,
                "--repeats",
                "0",
                "--out",
                "o",
            ],
            &["--repeats"],
        ),
        flags(
            "solve --shift-ms -1",
            &[
                "solve",
                "--instances",
                &inst,
                "--solvers",
                "greedy",
                "--solvers-dir",
                &solvers,
                "--shift-ms=-1",
                "--out",
                "o",
            ],
            &["--shift-ms"],
        ),
    ]
}

#[test]
fn every_bad_input_exits_2_naming_file_and_field_and_leaves_nothing() {
    let cases: Vec<Case> = [
        scenario_cases(),
        replay_cases(),
        instance_cases(),
        experiment_cases(),
        solver_cases(),
        flag_cases(),
    ]
    .into_iter()
    .flatten()
    .collect();
    assert!(cases.len() >= 80, "only {} cases", cases.len());
    let failures: Vec<String> = cases.iter().filter_map(|c| check(c).err()).collect();
    assert!(
        failures.is_empty(),
        "{} of {} bad inputs were not handled:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

/// A small sweep: 2 cells × 4 seeds × 40 steps of greedy.
fn small_experiment(dir: &Path) -> PathBuf {
    let base = repo().join("experiments/paper-base.toml");
    let p = dir.join("small.toml");
    std::fs::write(
        &p,
        format!(
            "name = \"small\"\nscenario = \"{}\"\nsolver = \"greedy\"\nmaster_seed = 7\nseeds = 4\nsteps = 40\n[grid]\ncastaways = [3]\nagents = [2, 3]\n",
            base.display()
        ),
    )
    .unwrap();
    p
}

fn sweep(dir: &Path, exp: &Path, out: &str) -> Command {
    let mut c = Command::new(BIN);
    c.args([
        "sweep",
        &exp.display().to_string(),
        "--out",
        out,
        "--jobs",
        "1",
        "--solvers-dir",
        &repo().join("solvers").display().to_string(),
    ])
    .current_dir(dir)
    .stdin(Stdio::null())
    .stdout(Stdio::null())
    .stderr(Stdio::piped());
    c
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_default()
}

/// No temporary, lock or half-replaced folder anywhere under `dir`.
fn assert_no_strays(dir: &Path) {
    let strays: Vec<String> = tree(dir)
        .into_iter()
        .filter(|p| {
            let name = p.rsplit('/').next().unwrap_or(p);
            name.ends_with(".tmp")
                || name.contains(".lock")
                || name.contains(".tmp-")
                || name.contains(".old-")
        })
        .collect();
    assert!(strays.is_empty(), "stray files: {strays:?}");
}

/// A deterministic sequence of kill delays (ms), no clock or entropy.
fn delays(n: usize, max_ms: u64) -> Vec<u64> {
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            5 + x % max_ms
        })
        .collect()
}

#[test]
fn killed_sweeps_resume_to_the_uninterrupted_result() {
    let dir = tempfile::tempdir().unwrap();
    let exp = small_experiment(dir.path());
    let ok = sweep(dir.path(), &exp, "reference").output().unwrap();
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let reference = read(&dir.path().join("reference/runs.csv"));
    assert!(reference.lines().count() == 9, "{reference}");
    for (i, ms) in delays(12, 150).into_iter().enumerate() {
        let mut child = sweep(dir.path(), &exp, "killed").spawn().unwrap();
        std::thread::sleep(Duration::from_millis(ms));
        let _ = child.kill();
        let _ = child.wait();
        if i % 3 == 2 {
            // Resume, then kill again later.
            let out = sweep(dir.path(), &exp, "killed").output().unwrap();
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
    }
    let out = sweep(dir.path(), &exp, "killed").output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(read(&dir.path().join("killed/runs.csv")), reference);
    assert_eq!(
        read(&dir.path().join("killed/separations.csv")),
        read(&dir.path().join("reference/separations.csv"))
    );
    assert_no_strays(dir.path());
}

/// `instances.csv` without its wall-clock columns.
fn untimed(csv: &str) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_reader(csv.as_bytes());
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let timing = ["wall_us", "cold_us", "timed", "stable"];
    r.records()
        .map(|rec| {
            rec.unwrap()
                .iter()
                .zip(&header)
                .filter(|(_, h)| !timing.contains(&h.as_str()))
                .map(|(v, _)| v.to_string())
                .collect()
        })
        .collect()
}

#[test]
fn killed_solves_resume_to_the_uninterrupted_result() {
    let dir = tempfile::tempdir().unwrap();
    let inst = dir.path().join("inst");
    std::fs::create_dir_all(&inst).unwrap();
    let lib = repo().join("scenarios/instances");
    let mut names: Vec<_> = std::fs::read_dir(&lib)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".json") && n.starts_with("k3-"))
        .collect();
    names.sort();
    for n in names.iter().step_by(8).take(24) {
        std::fs::copy(lib.join(n), inst.join(n)).unwrap();
    }
    let solve = |out: &str| {
        let mut c = Command::new(BIN);
        c.args([
            "solve",
            "--instances",
            "inst",
            "--solvers",
            "exhaustive,greedy",
            "--repeats",
            "2",
            "--solvers-dir",
            &repo().join("solvers").display().to_string(),
            "--out",
            out,
        ])
        .current_dir(dir.path())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
        c
    };
    let ok = solve("reference").output().unwrap();
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let reference = untimed(&read(&dir.path().join("reference/instances.csv")));
    assert_eq!(
        reference.len(),
        2 * names.iter().step_by(8).take(24).count()
    );
    for ms in delays(10, 80) {
        let mut child = solve("killed").spawn().unwrap();
        std::thread::sleep(Duration::from_millis(ms));
        let _ = child.kill();
        let _ = child.wait();
    }
    let out = solve("killed").output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        untimed(&read(&dir.path().join("killed/instances.csv"))),
        reference
    );
    assert_no_strays(dir.path());
}

#[test]
fn a_second_writer_is_refused_naming_the_folder_and_the_holder() {
    let dir = tempfile::tempdir().unwrap();
    let exp = small_experiment(dir.path());
    let mut first = sweep(dir.path(), &exp, "shared").spawn().unwrap();
    let lock = dir.path().join("shared/.castaway.lock");
    // Wait until the first writer holds the lock and wrote its pid.
    let mut waited = 0;
    while read(&lock).trim().is_empty() && waited < 10_000 {
        std::thread::sleep(Duration::from_millis(2));
        waited += 2;
    }
    let second = sweep(dir.path(), &exp, "shared").output().unwrap();
    let first_pid = first.id().to_string();
    let status = first.wait().unwrap();
    assert!(status.success());
    let err = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(2), "{err}");
    assert!(err.contains("shared") && err.contains("--out"), "{err}");
    assert!(err.contains(&format!("pid {first_pid}")), "{err}");
    // The first writer's result is whole, and the lock is gone.
    assert_eq!(read(&dir.path().join("shared/runs.csv")).lines().count(), 9);
    assert_no_strays(dir.path());
    // Once it is done, the folder is free again (and resumes with nothing to do).
    let again = sweep(dir.path(), &exp, "shared").output().unwrap();
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
}

#[test]
fn solve_keeps_other_solvers_rows_and_refuses_a_foreign_file() {
    let dir = tempfile::tempdir().unwrap();
    let inst = dir.path().join("inst");
    std::fs::create_dir_all(&inst).unwrap();
    for n in [
        "k3-c01-n01-dense-t0000-a00.json",
        "k3-c01-n01-dense-t0010-a00.json",
    ] {
        std::fs::copy(repo().join("scenarios/instances").join(n), inst.join(n)).unwrap();
    }
    let solvers = repo().join("solvers").display().to_string();
    for s in ["exhaustive", "bnb"] {
        let out = castaway(
            dir.path(),
            &[
                "solve",
                "--instances",
                "inst",
                "--solvers",
                s,
                "--repeats",
                "1",
                "--solvers-dir",
                &solvers,
                "--out",
                "o",
            ],
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let rows = untimed(&read(&dir.path().join("o/instances.csv")));
    let mut solvers_seen: Vec<&str> = rows.iter().map(|r| r[1].as_str()).collect();
    solvers_seen.sort();
    assert_eq!(solvers_seen, ["bnb", "bnb", "exhaustive", "exhaustive"]);
    std::fs::create_dir_all(dir.path().join("f")).unwrap();
    std::fs::write(
        dir.path().join("f/instances.csv"),
        "mine,not,yours\n1,2,3\n",
    )
    .unwrap();
    let out = castaway(
        dir.path(),
        &[
            "solve",
            "--instances",
            "inst",
            "--solvers",
            "greedy",
            "--solvers-dir",
            &solvers,
            "--out",
            "f",
        ],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("instances.csv"), "{err}");
    assert_eq!(
        read(&dir.path().join("f/instances.csv")),
        "mine,not,yours\n1,2,3\n"
    );
}

#[test]
fn run_replaces_its_folder_whole_and_refuses_a_foreign_one() {
    let dir = tempfile::tempdir().unwrap();
    let scen = repo().join("scenarios/calm-sea.toml").display().to_string();
    let solvers = repo().join("solvers").display().to_string();
    let run = |steps: &str, out: &str| {
        castaway(
            dir.path(),
            &[
                "run",
                &scen,
                "--steps",
                steps,
                "--solver",
                "greedy",
                "--solvers-dir",
                &solvers,
                "--out",
                out,
            ],
        )
    };
    assert!(run("5", "r").status.success());
    assert!(run("7", "r").status.success());
    let summary = read(&dir.path().join("r/summary.json"));
    assert!(summary.contains("\"steps\": 7"), "{summary}");
    // agents.csv: a header and 2 agents × 8 states.
    assert_eq!(read(&dir.path().join("r/agents.csv")).lines().count(), 17);
    assert_no_strays(dir.path());
    std::fs::create_dir_all(dir.path().join("home")).unwrap();
    std::fs::write(dir.path().join("home/notes.txt"), "keep").unwrap();
    let out = run("5", "home");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("notes.txt") && err.contains("--out"), "{err}");
    assert_eq!(tree(&dir.path().join("home")), ["notes.txt"]);
}

#[test]
fn merge_accepts_overlapping_runs_that_differ_only_in_timing() {
    let dir = tempfile::tempdir().unwrap();
    let exp = small_experiment(dir.path());
    for out in ["a", "b"] {
        let o = sweep(dir.path(), &exp, out).output().unwrap();
        assert!(o.status.success());
    }
    let out = castaway(dir.path(), &["merge", "a", "b", "--out", "m"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        read(&dir.path().join("m/runs.csv")),
        read(&dir.path().join("a/runs.csv"))
    );
    assert_no_strays(dir.path());
}
