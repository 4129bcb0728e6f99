//! Docs that hold as written (issue 21): figures cited in the README, in
//! `--help` and in `scenarios/instances/README.md` are checked against the
//! committed results and files they cite. A cited figure is right when it
//! equals its source rounded to as many significant digits as it is written
//! with ("about 4×" for a source of 4.17×), and counts are exact.

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;

fn read(path: &str) -> String {
    fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The number (digits, `.` and thousands `,`) right after the first `prefix` in `text`.
fn number_after(text: &str, prefix: &str) -> Option<f64> {
    let p = text.find(prefix)? + prefix.len();
    let digits: String = text[p..]
        .chars()
        .take_while(|c| c.is_ascii_digit() || *c == '.' || *c == ',')
        .filter(|c| *c != ',')
        .collect();
    digits.trim_end_matches('.').parse().ok()
}

/// Significant digits of a figure as written (`4` → 1, `44` → 2, `4.2` → 2).
fn significant_digits(written: &str) -> i32 {
    written
        .trim_start_matches(['0', '.'])
        .chars()
        .filter(char::is_ascii_digit)
        .count()
        .max(1) as i32
}

/// `x` rounded to `digits` significant digits.
fn round_sig(x: f64, digits: i32) -> f64 {
    let mag = x.abs().log10().floor() as i32;
    let scale = 10f64.powi(digits - 1 - mag);
    (x * scale).round() / scale
}

/// Whether `written` is `source` rounded to the digits it is written with.
fn rounds_to(written: &str, source: f64) -> bool {
    let w: f64 = written.parse().unwrap();
    (round_sig(source, significant_digits(written)) - w).abs() <= 1e-9 * w.abs().max(1.0)
}

/// bnb's median per-instance wall-time ratio to exhaustive in a committed
/// solve report ("Paired ratios against `exhaustive`").
fn bnb_ratio(report: &str) -> f64 {
    let text = read(report);
    let section = &text[text
        .find("## Paired ratios against `exhaustive`")
        .unwrap_or_else(|| panic!("{report}: no paired ratios"))..];
    let row = section
        .lines()
        .find(|l| l.starts_with("| bnb |"))
        .unwrap_or_else(|| panic!("{report}: no bnb row"));
    row.split('|')
        .nth(2)
        .unwrap()
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

/// The figures of "about A× faster at K = 3[ and B× at K = 5]" in `text`.
fn speed_claims(text: &str, file: &str) -> Vec<(usize, String)> {
    let p = text
        .find("about ")
        .and_then(|_| text.find("× faster at K = 3"))
        .unwrap_or_else(|| panic!("{file}: no bnb speed claim"));
    let before = &text[..p];
    let a = before.rsplit("about ").next().unwrap().trim().to_string();
    let mut out = vec![(3, a)];
    let rest = &text[p..];
    let line_end = rest.find('\n').unwrap_or(rest.len());
    if let Some(q) = rest[..line_end].find("× at K = 5") {
        let b = rest[..q].rsplit(' ').next().unwrap().to_string();
        out.push((5, b));
    }
    out
}

fn check_speed_claims(text: &str, file: &str) {
    let claims = speed_claims(text, file);
    assert!(!claims.is_empty());
    for (k, written) in claims {
        let ratio = bnb_ratio(&format!("results/solve/k{k}/report.md"));
        let speedup = 1.0 / ratio;
        assert!(
            rounds_to(&written, speedup),
            "{file} says bnb is about {written}× faster than exhaustive at K = {k}, but \
             results/solve/k{k}/report.md gives a median wall-time ratio of {ratio} (≈ {speedup:.3}×)"
        );
    }
}

#[test]
fn rounding_rule() {
    assert!(rounds_to("4", 1.0 / 0.240));
    assert!(rounds_to("44", 1.0 / 0.0227));
    assert!(!rounds_to("24", 1.0 / 0.240));
    assert!(!rounds_to("400", 1.0 / 0.0227));
    assert!(rounds_to("1.9", 1.924867));
    assert!(!rounds_to("1.4", 1.924867));
}

#[test]
fn the_bnb_speed_up_in_the_readme_and_help_is_the_committed_one() {
    check_speed_claims(&read("README.md"), "README.md");
    // `castaway run --help` (the doc comment of `--solver`).
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_castaway"))
        .args(["run", "--help"])
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&out.stdout).into_owned();
    check_speed_claims(&help, "castaway run --help");
}

/// The library's composition as the README's tables write it.
fn composition_tables(dir: &Path) -> (usize, String, BTreeMap<usize, usize>, u64) {
    let mut by: BTreeMap<(&str, usize), BTreeMap<String, usize>> = BTreeMap::new();
    let mut per_k: BTreeMap<usize, usize> = BTreeMap::new();
    let (mut n, mut bytes) = (0, 0u64);
    for e in fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_none_or(|x| x != "json") {
            continue;
        }
        bytes += fs::metadata(&p).unwrap().len();
        let v: serde_json::Value = serde_json::from_str(&fs::read_to_string(&p).unwrap()).unwrap();
        let t = &v["tags"];
        let k = t["horizon"].as_u64().unwrap() as usize;
        n += 1;
        *per_k.entry(k).or_insert(0) += 1;
        for (name, key) in [
            ("C (castaways)", t["castaways"].to_string()),
            ("N (agents)", t["agents"].to_string()),
            ("layout", t["layout"].as_str().unwrap().to_string()),
        ] {
            *by.entry((name, k))
                .or_default()
                .entry(format!("{key:0>2}"))
                .or_insert(0) += 1;
        }
    }
    let mut md = String::new();
    for name in ["C (castaways)", "N (agents)", "layout"] {
        let keys: std::collections::BTreeSet<String> = by
            .iter()
            .filter(|((nm, _), _)| *nm == name)
            .flat_map(|(_, m)| m.keys().cloned())
            .collect();
        let shown = |k: &String| k.trim_start_matches('0').to_string();
        md.push_str(&format!(
            "| {name} | {} |\n|---|{}\n",
            keys.iter().map(shown).collect::<Vec<_>>().join(" | "),
            "---|".repeat(keys.len())
        ));
        for k in per_k.keys() {
            let m = &by[&(name, *k)];
            md.push_str(&format!(
                "| K = {k} | {} |\n",
                keys.iter()
                    .map(|key| m.get(key).copied().unwrap_or(0).to_string())
                    .collect::<Vec<_>>()
                    .join(" | ")
            ));
        }
        md.push('\n');
    }
    (n, md, per_k, bytes)
}

#[test]
fn the_instance_readme_describes_the_committed_library() {
    let readme = read("scenarios/instances/README.md");
    let (n, tables, per_k, bytes) = composition_tables(Path::new("scenarios/instances"));
    assert_eq!(
        number_after(&readme, "# Frozen instance library\n\n"),
        Some(n as f64),
        "the README's opening count"
    );
    assert!(
        readme.contains(&tables),
        "scenarios/instances/README.md lacks the composition tables of the folder:\n{tables}"
    );
    let counts: Vec<String> = per_k
        .iter()
        .map(|(k, c)| format!("{c} instances have K = {k}"))
        .collect();
    for c in &counts {
        assert!(readme.contains(c.as_str()), "README lacks `{c}`");
    }
    // "(68 of each with `mean` visibility and 68 with `expected`)".
    let mut by_vis: BTreeMap<(u64, String), usize> = BTreeMap::new();
    for e in fs::read_dir("scenarios/instances").unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "json") {
            let v: serde_json::Value =
                serde_json::from_str(&fs::read_to_string(&p).unwrap()).unwrap();
            let vis = v["problem"]["visibility"]
                .as_str()
                .unwrap_or("mean")
                .to_string();
            *by_vis
                .entry((v["tags"]["horizon"].as_u64().unwrap(), vis))
                .or_insert(0) += 1;
        }
    }
    let (mean, expected) = (
        by_vis.get(&(3, "mean".into())).copied().unwrap_or(0),
        by_vis.get(&(3, "expected".into())).copied().unwrap_or(0),
    );
    assert!(
        by_vis
            .iter()
            .all(|((_, v), n)| *n == if v == "mean" { mean } else { expected }),
        "{by_vis:?}"
    );
    let flat = readme.replace('\n', " ");
    let phrase = format!("({mean} of each with `mean` visibility and {expected} with `expected`)");
    assert!(
        flat.contains(&phrase),
        "README lacks `{phrase}`: {by_vis:?}"
    );
    let mb = bytes as f64 / 1e6;
    let written = flat
        .split("the library is about ")
        .nth(1)
        .and_then(|r| r.split(" MB").next())
        .expect("the library's size");
    assert!(
        rounds_to(written, mb),
        "about {written} MB, the files hold {mb:.3} MB"
    );
    // Every sources folder is counted.
    for (folder, prefix) in [
        ("sources", "`sources/` holds "),
        ("sources-robust", "`sources-robust/` holds "),
    ] {
        let files = fs::read_dir(Path::new("scenarios/instances").join(folder))
            .unwrap()
            .filter(|e| {
                e.as_ref()
                    .unwrap()
                    .path()
                    .extension()
                    .is_some_and(|x| x == "toml")
            })
            .count();
        assert_eq!(
            number_after(&readme, prefix),
            Some(files as f64),
            "README: {prefix}"
        );
    }
}

/// The README's regeneration commands extract from every sources folder into
/// the library and clear the folder only before the first one, so they
/// rebuild the whole library (not half of it).
#[test]
fn the_instance_regeneration_commands_rebuild_the_whole_library() {
    let readme = read("scenarios/instances/README.md");
    let block = readme
        .split("## Regenerating")
        .nth(1)
        .and_then(|r| r.split("```sh").nth(1))
        .and_then(|r| r.split("```").next())
        .expect("a sh block under ## Regenerating");
    let commands: Vec<String> = block
        .replace("\\\n", " ")
        .lines()
        .filter(|l| l.contains("instances extract"))
        .map(str::to_string)
        .collect();
    let folders: Vec<String> = fs::read_dir("scenarios/instances")
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert!(folders.len() >= 2, "{folders:?}");
    for f in &folders {
        assert!(
            commands
                .iter()
                .any(|c| c.contains(&format!("--scenarios scenarios/instances/{f} "))),
            "no regeneration command extracts scenarios/instances/{f}: {commands:?}"
        );
    }
    for (i, c) in commands.iter().enumerate() {
        assert!(c.contains("--out scenarios/instances"), "{c}");
        assert_eq!(
            c.contains("--clean"),
            i == 0,
            "only the first command may clear the library: {c}"
        );
    }
}

/// The README's main-job paragraph counts the scenarios and missions that its
/// command flies.
#[test]
fn the_main_job_counts_are_those_of_its_command() {
    let readme = read("README.md");
    let line = readme
        .lines()
        .find(|l| l.starts_with("cargo run --release -- compare --scenarios scenarios/ "))
        .expect("the main-job command");
    let arg = |name: &str| {
        line.split(&format!("{name} "))
            .nth(1)
            .and_then(|r| r.split_whitespace().next())
            .unwrap()
            .to_string()
    };
    let solvers = arg("--solvers").split(',').count();
    let seeds = arg("--seeds");
    let (a, b) = seeds.split_once("..").unwrap();
    let a: usize = a.parse().unwrap();
    let n_seeds = match b.strip_prefix('=') {
        Some(b) => b.parse::<usize>().unwrap() + 1 - a,
        None => b.parse::<usize>().unwrap() - a,
    };
    let scenarios = fs::read_dir("scenarios")
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == "toml"))
        .count();
    let para = readme
        .split("What the main job flies: ")
        .nth(1)
        .expect("the main-job paragraph");
    assert_eq!(
        number_after(para, "each of the "),
        Some(scenarios as f64),
        "scenario files in scenarios/"
    );
    let missions = scenarios * solvers * n_seeds;
    assert!(
        para.replace('\n', " ")
            .contains(&format!(" {missions} missions")),
        "the paragraph should count {missions} missions"
    );
}

/// The README's mcts figure is the solved share of mcts without a budget in
/// the committed budget study.
#[test]
fn the_mcts_optima_in_the_readme_are_the_budget_studys() {
    let readme = read("README.md");
    let cited = readme
        .split(" optima at K = 5 with its default")
        .next()
        .and_then(|r| r.rsplit(' ').next())
        .unwrap()
        .to_string();
    let report = read("results/budget/k5/report.md");
    let row = report
        .lines()
        .find(|l| l.starts_with("| mcts | unlimited |"))
        .expect("mcts without a budget in results/budget/k5/report.md");
    let share = row
        .split('(')
        .nth(1)
        .and_then(|r| r.split(')').next())
        .unwrap();
    assert_eq!(
        cited, share,
        "README cites {cited}, the budget study has {share}"
    );
}

/// The instructions of one gate case in the committed baseline.
fn baseline_instructions(case: &str) -> f64 {
    read("benches/baseline/instructions.csv")
        .lines()
        .find_map(|l| l.strip_prefix(&format!("{case},")))
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("{case} is not in benches/baseline/instructions.csv"))
}

/// results/solve/README.md's cost of `expected` visibility is the ratio of
/// the gate cases it names, in the committed baseline.
#[test]
fn the_expected_visibility_costs_in_the_solve_readme_are_the_gates() {
    let readme = read("results/solve/README.md");
    for (prefix, case) in [
        ("bnb with `expected` visibility costs ", "k3-c5"),
        ("× (k3-c5) and ", "k3-c9"),
    ] {
        let start = readme
            .find(prefix)
            .unwrap_or_else(|| panic!("results/solve/README.md lost `{prefix}`"))
            + prefix.len();
        let written: String = readme[start..]
            .chars()
            .take_while(|c| c.is_ascii_digit() || *c == '.')
            .collect();
        let ratio = baseline_instructions(&format!("solve/bnb/{case}-expected"))
            / baseline_instructions(&format!("solve/bnb/{case}-expected-as-mean"));
        assert!(
            rounds_to(&written, ratio),
            "results/solve/README.md says {written}× for {case}, the baseline gives {ratio:.3}×"
        );
    }
}
