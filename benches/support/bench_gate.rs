//! Helper of the CI regression gate `benches/gate` (see `docs/benchmarks.md`).
//!
//! ```text
//! bench_gate workcounts                      work counts CSV of the subset, on stdout
//! bench_gate instructions FILE.jsonl         gungraun `--output-format=json` lines -> CSV
//! bench_gate compare workcounts|instructions BASELINE CURRENT [--tolerance PCT] [--partial]
//! ```
//!
//! Work counts are `SolveStats::nodes` and `evaluations` of one solve per
//! backend and case (`cases.rs`), with an unlimited budget, so they are the same
//! on every machine (MODEL.md §7–§8 fix the problem; the backends are
//! deterministic). `compare` exits 1 on a regression and names each one.

use std::fmt::Write as _;
use std::process::ExitCode;

#[path = "cases.rs"]
mod cases;
#[path = "compare.rs"]
mod compare;

const USAGE: &str = "usage: bench_gate workcounts
       bench_gate instructions FILE.jsonl
       bench_gate compare workcounts|instructions BASELINE CURRENT [--tolerance PCT] [--partial]";

/// `solve/<backend>/<case>` from gungraun's group, function and id: the
/// function name loses a `<group>_` prefix, underscores become hyphens.
fn bench_key(group: &str, function: &str, id: &str) -> String {
    let function = function
        .strip_prefix(&format!("{group}_"))
        .unwrap_or(function);
    format!("{group}/{function}/{id}").replace('_', "-")
}

/// The callgrind `Ir` total of one gungraun JSON summary line.
fn instructions_of(line: &str) -> Result<(String, u64), String> {
    let v: serde_json::Value =
        serde_json::from_str(line).map_err(|e| format!("not a gungraun JSON line: {e}"))?;
    let s = |k: &str| v.get(k).and_then(|x| x.as_str()).unwrap_or("");
    let key = bench_key(s("group"), s("function_name"), s("id"));
    let profiles = v
        .get("profiles")
        .and_then(|p| p.as_array())
        .ok_or_else(|| format!("{key}: no profiles"))?;
    for p in profiles {
        if p.get("tool").and_then(|t| t.as_str()) != Some("Callgrind") {
            continue;
        }
        let ir = p
            .pointer("/data/total/metrics/Callgrind/Ir/values/new")
            .or_else(|| p.pointer("/data/total/metrics/Ir/values/new"))
            .ok_or_else(|| format!("{key}: no Callgrind Ir metric"))?;
        let n = ir
            .as_u64()
            .or_else(|| ir.get("Int").and_then(|x| x.as_u64()))
            .or_else(|| ir.as_f64().map(|f| f as u64))
            .ok_or_else(|| format!("{key}: Ir is not a number: {ir}"))?;
        return Ok((key, n));
    }
    Err(format!("{key}: no Callgrind profile"))
}

fn instructions(path: &str) -> Result<String, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let mut rows = Vec::new();
    for line in text.lines().filter(|l| l.trim_start().starts_with('{')) {
        rows.push(instructions_of(line)?);
    }
    if rows.is_empty() {
        return Err(format!("{path}: no gungraun JSON lines"));
    }
    rows.sort();
    let mut out = String::from("benchmark,instructions\n");
    for (key, n) in rows {
        let _ = writeln!(out, "{key},{n}");
    }
    Ok(out)
}

fn compare_files(args: &[String]) -> Result<bool, String> {
    let [kind, baseline, current, rest @ ..] = args else {
        return Err(USAGE.to_string());
    };
    let (key_columns, mut policy) = match kind.as_str() {
        "workcounts" => (2, compare::Policy::Exact),
        "instructions" => (1, compare::Policy::Tolerance(3.0)),
        other => return Err(format!("unknown table kind `{other}`\n{USAGE}")),
    };
    let mut partial = false;
    let mut it = rest.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--partial" => partial = true,
            "--tolerance" => {
                let t: f64 = it
                    .next()
                    .and_then(|t| t.parse().ok())
                    .filter(|t: &f64| t.is_finite() && *t >= 0.0)
                    .ok_or("--tolerance needs a percentage >= 0")?;
                policy = compare::Policy::Tolerance(t);
            }
            other => return Err(format!("unknown option `{other}`\n{USAGE}")),
        }
    }
    let read = |p: &str| std::fs::read_to_string(p).map_err(|e| format!("{p}: {e}"));
    let base = compare::parse_table(&read(baseline)?, key_columns, baseline)?;
    let cur = compare::parse_table(&read(current)?, key_columns, current)?;
    let report = compare::compare(&base, &cur, policy, partial);
    let rule = match policy {
        compare::Policy::Exact => "exact".to_string(),
        compare::Policy::Tolerance(t) => format!("tolerance +{t} %"),
    };
    println!("{kind} vs {baseline} ({rule}):");
    print!("{}", report.text);
    for n in &report.notes {
        println!("note: {n}");
    }
    for f in &report.failures {
        println!("FAIL: {f}");
    }
    Ok(report.passed())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("workcounts") => cases::workcounts_with(&cases::slowed).map(|t| {
            print!("{t}");
            true
        }),
        Some("instructions") => match args.get(1) {
            Some(path) => instructions(path).map(|t| {
                print!("{t}");
                true
            }),
            None => Err(USAGE.to_string()),
        },
        Some("compare") => compare_files(&args[1..]),
        _ => Err(USAGE.to_string()),
    };
    match result {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("bench_gate: {e}");
            ExitCode::from(2)
        }
    }
}
