//! Without a terminal (stderr piped, as in a batch job), `solve` prints a
//! plain progress line every `CASTAWAY_PROGRESS_SECS` seconds (5 by default)
//! and nothing when it ends sooner.

use std::path::Path;
use std::process::Command;

/// `castaway solve` of `bnb-continuous` (about a millisecond a solve) on 24
/// frozen K = 3 instances, with stderr piped; returns stderr.
fn solve_piped(every: Option<&str>) -> String {
    let dir = tempfile::tempdir().unwrap();
    let lib = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/instances");
    let inst = dir.path().join("instances");
    std::fs::create_dir(&inst).unwrap();
    let mut names: Vec<_> = std::fs::read_dir(&lib)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.starts_with("k3-") && n.ends_with(".json") && !n.contains("robust"))
        .collect();
    names.sort();
    for n in names.iter().take(24) {
        std::fs::copy(lib.join(n), inst.join(n)).unwrap();
    }
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_castaway"));
    cmd.args([
        "solve",
        "--solvers",
        "bnb-continuous",
        "--repeats",
        "1",
        "--jobs",
        "1",
    ])
    .arg("--instances")
    .arg(&inst)
    .arg("--out")
    .arg(dir.path().join("out"))
    .current_dir(env!("CARGO_MANIFEST_DIR"));
    match every {
        Some(s) => cmd.env("CASTAWAY_PROGRESS_SECS", s),
        None => cmd.env_remove("CASTAWAY_PROGRESS_SECS"),
    };
    let out = cmd.output().unwrap();
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(out.status.success(), "{stderr}");
    stderr
}

#[test]
fn solve_without_a_terminal_prints_progress_lines() {
    // Every millisecond: a run of some tens of milliseconds prints lines.
    let stderr = solve_piped(Some("0.001"));
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("solve: "))
        .collect();
    assert!(!lines.is_empty(), "no progress line: {stderr}");
    for l in &lines {
        assert!(l.contains("/24 (") && l.contains(" after "), "{l}");
    }
    // The default interval (5 s) is longer than this run: no line.
    let quiet = solve_piped(None);
    assert!(!quiet.lines().any(|l| l.starts_with("solve: ")), "{quiet}");
}
