//! The JSON Schemas of protocol v1 (`docs/schema/`, issue 26) against real
//! messages: every frozen instance's problem, and every message of real
//! conversations with the example planners (`trace = true` writes them to
//! the log), both directions. The validator is a small one, written for the
//! keywords these schemas use (it refuses any other keyword, so no part of a
//! schema goes unchecked); `.ci/run` also checks the same schemas and a
//! transcript with the reference `jsonschema` package (tests/external_examples.rs).
//!
//! Python: `$CASTAWAY_PYTHON`, else `python3` on `PATH`; the tests fail without it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every schema of docs/schema by file name.
fn schemas() -> BTreeMap<String, Value> {
    let dir = repo().join("docs/schema");
    std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let v: Value = serde_json::from_str(&std::fs::read_to_string(e.path()).unwrap())
                .unwrap_or_else(|err| panic!("{name}: {err}"));
            (name, v)
        })
        .collect()
}

const KEYWORDS: &[&str] = &[
    "$schema",
    "$id",
    "title",
    "description",
    "type",
    "properties",
    "required",
    "additionalProperties",
    "items",
    "minItems",
    "maxItems",
    "enum",
    "const",
    "minimum",
    "maximum",
    "exclusiveMinimum",
    "oneOf",
    "$ref",
];

fn is_type(v: &Value, t: &str) -> bool {
    match t {
        "object" => v.is_object(),
        "array" => v.is_array(),
        "string" => v.is_string(),
        "boolean" => v.is_boolean(),
        "null" => v.is_null(),
        "number" => v.is_number(),
        "integer" => v.is_u64() || v.is_i64() || v.as_f64().is_some_and(|x| x.fract() == 0.0),
        other => panic!("unknown type {other}"),
    }
}

/// The errors of `v` against `schema` (empty: valid), at JSON path `at`.
fn check(
    all: &BTreeMap<String, Value>,
    schema: &Value,
    v: &Value,
    at: &str,
    out: &mut Vec<String>,
) {
    let s = schema.as_object().expect("a schema is an object");
    for k in s.keys() {
        assert!(
            KEYWORDS.contains(&k.as_str()),
            "the validator does not know `{k}`"
        );
    }
    if let Some(r) = s.get("$ref").and_then(Value::as_str) {
        check(all, &all[r], v, at, out);
    }
    if let Some(t) = s.get("type") {
        let ok = match t {
            Value::String(t) => is_type(v, t),
            Value::Array(ts) => ts.iter().any(|t| is_type(v, t.as_str().unwrap())),
            _ => panic!("bad type"),
        };
        if !ok {
            out.push(format!("{at}: {v} is not of type {t}"));
            return;
        }
    }
    if let Some(c) = s.get("const") {
        if c != v {
            out.push(format!("{at}: {v} is not {c}"));
        }
    }
    if let Some(Value::Array(e)) = s.get("enum") {
        if !e.contains(v) {
            out.push(format!("{at}: {v} is not one of {e:?}"));
        }
    }
    if let (Some(x), Some(lo)) = (v.as_f64(), s.get("minimum").and_then(Value::as_f64)) {
        if x < lo {
            out.push(format!("{at}: {x} < {lo}"));
        }
    }
    if let (Some(x), Some(hi)) = (v.as_f64(), s.get("maximum").and_then(Value::as_f64)) {
        if x > hi {
            out.push(format!("{at}: {x} > {hi}"));
        }
    }
    if let (Some(x), Some(lo)) = (
        v.as_f64(),
        s.get("exclusiveMinimum").and_then(Value::as_f64),
    ) {
        if x <= lo {
            out.push(format!("{at}: {x} ≤ {lo}"));
        }
    }
    if let Some(Value::Array(alts)) = s.get("oneOf") {
        let passing = alts
            .iter()
            .filter(|a| {
                let mut e = Vec::new();
                check(all, a, v, at, &mut e);
                e.is_empty()
            })
            .count();
        if passing != 1 {
            out.push(format!("{at}: {passing} alternatives of oneOf match"));
        }
    }
    if let Value::Array(items) = v {
        let n = items.len() as u64;
        if s.get("minItems")
            .and_then(Value::as_u64)
            .is_some_and(|m| n < m)
        {
            out.push(format!("{at}: {n} items, fewer than minItems"));
        }
        if s.get("maxItems")
            .and_then(Value::as_u64)
            .is_some_and(|m| n > m)
        {
            out.push(format!("{at}: {n} items, more than maxItems"));
        }
        if let Some(item) = s.get("items") {
            for (i, x) in items.iter().enumerate() {
                check(all, item, x, &format!("{at}[{i}]"), out);
            }
        }
    }
    if let Value::Object(o) = v {
        let props = s.get("properties").and_then(Value::as_object);
        for r in s
            .get("required")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            if !o.contains_key(r.as_str().unwrap()) {
                out.push(format!("{at}: missing `{}`", r.as_str().unwrap()));
            }
        }
        for (k, x) in o {
            match props.and_then(|p| p.get(k)) {
                Some(p) => check(all, p, x, &format!("{at}.{k}"), out),
                None if s.get("additionalProperties") == Some(&Value::Bool(false)) => {
                    out.push(format!("{at}: unknown field `{k}`"))
                }
                None => {}
            }
        }
    }
}

fn errors(all: &BTreeMap<String, Value>, schema: &str, v: &Value) -> Vec<String> {
    let mut out = Vec::new();
    check(all, &all[schema], v, "$", &mut out);
    out
}

#[test]
fn every_schema_is_draft_2020_12_with_known_keywords_only() {
    let all = schemas();
    assert_eq!(
        all.len(),
        10,
        "one per message and the problem: {:?}",
        all.keys()
    );
    for (name, s) in &all {
        assert_eq!(
            s["$schema"], "https://json-schema.org/draft/2020-12/schema",
            "{name}"
        );
        assert_eq!(s["$id"], name.as_str());
        // Walking a schema with `null` visits every keyword of its top level.
        let mut e = Vec::new();
        check(&all, s, &Value::Null, "$", &mut e);
    }
}

#[test]
fn every_frozen_problem_matches_the_problem_schema() {
    let all = schemas();
    // The main library and the clutter instances (`objective = "irf"`,
    // `clutter_density`: the fields of issue 24).
    for (dir, least) in [
        ("scenarios/instances", 200),
        ("scenarios/instances-clutter", 28),
    ] {
        let mut n = 0;
        for e in std::fs::read_dir(repo().join(dir)).unwrap().flatten() {
            if e.path().extension().is_none_or(|x| x != "json") {
                continue;
            }
            let v: Value =
                serde_json::from_str(&std::fs::read_to_string(e.path()).unwrap()).unwrap();
            let errs = errors(&all, "problem.schema.json", &v["problem"]);
            assert!(errs.is_empty(), "{}: {errs:?}", e.path().display());
            n += 1;
        }
        assert!(n >= least, "{dir}: {n} instances");
    }
}

#[test]
fn the_validator_rejects_what_the_schemas_forbid() {
    let all = schemas();
    let bad = |schema: &str, text: &str| {
        let v: Value = serde_json::from_str(text).unwrap();
        assert!(
            !errors(&all, schema, &v).is_empty(),
            "{schema} accepted {text}"
        );
    };
    let good = |schema: &str, text: &str| {
        let v: Value = serde_json::from_str(text).unwrap();
        let e = errors(&all, schema, &v);
        assert!(e.is_empty(), "{schema} refused {text}: {e:?}");
    };
    good(
        "plan.schema.json",
        r#"{"type":"plan","id":1,"controls":[[0,0,0]],"status":"heuristic"}"#,
    );
    bad(
        "plan.schema.json",
        r#"{"type":"plan","id":1,"controls":[[0,0,0]]}"#,
    );
    bad(
        "plan.schema.json",
        r#"{"type":"plan","id":1,"controls":[[0,0]],"status":"heuristic"}"#,
    );
    bad(
        "plan.schema.json",
        r#"{"type":"plan","id":1,"controls":[],"status":"great"}"#,
    );
    bad(
        "plan.schema.json",
        r#"{"type":"plan","id":-1,"status":"heuristic"}"#,
    );
    bad("pong.schema.json", r#"{"type":"pong","id":1,"extra":true}"#);
    bad(
        "evaluate.schema.json",
        r#"{"type":"plan","id":1,"controls":[[0,0,0]]}"#,
    );
    bad(
        "evaluation.schema.json",
        r#"{"type":"evaluation","id":1,"objective":1,"feasible":true,"violation":{"step":1,"limit":"nowhere"},"evaluations_used":3,"evaluations_left":null,"time_left_ms":null,"error":null}"#,
    );
    let mut p: Value = serde_json::from_str(
        &std::fs::read_to_string(
            repo().join("scenarios/instances/k3-c01-n01-dense-t0010-a00.json"),
        )
        .unwrap(),
    )
    .unwrap();
    p["problem"]["horizon"] = Value::from("3");
    assert!(!errors(&all, "problem.schema.json", &p["problem"]).is_empty());
}

fn python() -> String {
    let py = std::env::var("CASTAWAY_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = std::process::Command::new(&py)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        ok,
        "no Python interpreter `{py}`: set CASTAWAY_PYTHON to a Python 3 (.ci/run does)"
    );
    py
}

/// Runs `castaway solve` with the example planner `script` under `trace = true`
/// on three instances (K = 3 and K = 5), `extra` in its solver file, and
/// returns the traced messages: (sent by castaway, the JSON).
pub fn transcript(dir: &Path, script: &str, extra: &str) -> Vec<(bool, Value)> {
    let inst = dir.join("instances");
    std::fs::create_dir_all(&inst).unwrap();
    for id in [
        "k3-c01-n01-dense-t0010-a00",
        "k3-c05-n04-sparse-robust-t0010-a01",
        "k5-c03-n04-sparse-t0010-a01",
    ] {
        std::fs::copy(
            repo().join(format!("scenarios/instances/{id}.json")),
            inst.join(format!("{id}.json")),
        )
        .unwrap();
    }
    let solver = dir.join("traced.toml");
    let script = repo().join("examples/planners").join(script);
    std::fs::write(
        &solver,
        format!(
            "name = \"traced\"\n{extra}\n[backend.external]\ncommand = [{:?}, {:?}]\nfingerprint = []\ntrace = true\n",
            python(),
            script.display().to_string()
        ),
    )
    .unwrap();
    let opts = castaway::solve::SolveOptions {
        instances: inst,
        solvers: vec![solver.display().to_string()],
        solvers_dir: repo().join("solvers"),
        out: dir.join("out"),
        jobs: 1,
        shift_ms: 1.0,
        rerun: false,
        horizon: None,
        repeats: 2,
    };
    let outcome = castaway::solve::run(&opts).unwrap();
    assert!(
        outcome.rows.iter().all(|r| r.error.is_none()),
        "{:?}",
        outcome.rows
    );
    let log = std::fs::read_to_string(dir.join("out/logs/traced-0.log")).unwrap();
    log.lines()
        .filter_map(|l| {
            let (sent, json) = if let Some(j) = l.strip_prefix("castaway: > ") {
                (true, j)
            } else {
                (false, l.strip_prefix("castaway: < ")?)
            };
            Some((sent, serde_json::from_str(json).unwrap()))
        })
        .collect()
}

/// The schema of a traced message.
pub fn schema_of(sent: bool, v: &Value) -> String {
    let t = v["type"].as_str().unwrap();
    match (sent, t) {
        (true, "hello") => "harness-hello.schema.json".into(),
        (false, "hello") => "planner-hello.schema.json".into(),
        (_, t) => format!("{t}.schema.json"),
    }
}

#[test]
fn real_conversations_match_the_schemas() {
    let all = schemas();
    let mut seen = std::collections::BTreeSet::new();
    // Greedy (a whole search per solve; under a work budget it asks until
    // castaway refuses) and random search (it stops when the budget is spent).
    let limited = "max_evaluations = 30\ntime_limit_ms = 60000";
    for (script, extra) in [
        ("greedy.py", ""),
        ("greedy.py", limited),
        ("random_search.py", limited),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let messages = transcript(dir.path(), script, extra);
        for (sent, v) in &messages {
            let schema = schema_of(*sent, v);
            let e = errors(&all, &schema, v);
            assert!(e.is_empty(), "{schema}: {e:?}\n{v}");
            seen.insert(schema);
            if v["type"] == "evaluation" && !v["error"].is_null() {
                seen.insert("evaluation refused".into());
            }
        }
    }
    // (The problem is checked inside every solve and ping.)
    for s in all.keys().filter(|s| *s != "problem.schema.json") {
        assert!(seen.contains(s), "no message of {s} was checked: {seen:?}");
    }
    assert!(seen.contains("evaluation refused"), "{seen:?}");
}
