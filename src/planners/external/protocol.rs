//! Protocol v1 between castaway and an external planner: one JSON object per
//! line (UTF-8, `\n`-terminated) on the planner's stdin and stdout. The
//! message-by-message description, with units and an annotated transcript, is
//! `docs/EXTERNAL-PLANNERS.md`; the JSON Schemas are `docs/schema/*.json`.
//!
//! Harness → planner: `hello`, `ping`, `solve`, `evaluation` (the answer to an
//! `evaluate`), `shutdown`. Planner → harness: `hello`, `pong`, `evaluate`,
//! `plan`. The problem of a `solve` is exactly the `problem` object of a frozen
//! instance file ([`crate::problem::Problem`], MODEL.md §7), serialised by the
//! same serde code.
//!
//! Outgoing messages are serialised into a buffer the caller reuses; incoming
//! lines parse into one flat [`Incoming`] record that refuses unknown fields,
//! so a typo in a planner fails loudly rather than being ignored.

use serde::{Deserialize, Serialize};

use crate::model::uav::Control;
use crate::problem::{Evaluation, Problem};

/// The protocol version this castaway speaks.
pub const PROTOCOL_VERSION: u32 = 1;

/// The longest line castaway reads from a planner (16 MiB, newline excluded):
/// a longer one is a protocol error, and the planner is stopped.
pub const MAX_LINE_BYTES: usize = 16 << 20;

/// The largest seed sent (2^53 − 1), so that a planner whose JSON numbers are
/// doubles (JavaScript, MATLAB) reads it exactly.
pub const SEED_MASK: u64 = (1 << 53) - 1;

#[derive(Serialize)]
struct HelloOut<'a> {
    #[serde(rename = "type")]
    kind: &'static str,
    protocol: u32,
    castaway: &'static str,
    solver: &'a str,
}

#[derive(Serialize)]
struct PingOut<'a> {
    #[serde(rename = "type")]
    kind: &'static str,
    id: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    problem: Option<&'a Problem>,
}

/// The budget of one solve as sent.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WireBudget {
    /// Milliseconds left until the deadline when the message was written;
    /// `None` without a time limit.
    pub time_limit_ms: Option<f64>,
    /// Evaluations the callbacks may spend; `None` when unlimited.
    pub max_evaluations: Option<u64>,
}

#[derive(Serialize)]
struct SolveOut<'a> {
    #[serde(rename = "type")]
    kind: &'static str,
    id: u64,
    problem: &'a Problem,
    budget: WireBudget,
    seed: u64,
}

#[derive(Serialize)]
struct ViolationOut {
    step: usize,
    limit: crate::model::uav::LimitViolation,
}

#[derive(Serialize)]
struct EvaluationOut<'a> {
    #[serde(rename = "type")]
    kind: &'static str,
    id: u64,
    objective: Option<f64>,
    feasible: Option<bool>,
    violation: Option<ViolationOut>,
    evaluations_used: u64,
    evaluations_left: Option<u64>,
    time_left_ms: Option<f64>,
    error: Option<&'a str>,
}

/// Appends `value` and a newline to `buf` (serde_json cannot fail on these
/// types: no maps with non-string keys, non-finite floats become `null`).
fn line<T: Serialize>(buf: &mut Vec<u8>, value: &T) {
    if serde_json::to_writer(&mut *buf, value).is_err() {
        buf.extend_from_slice(b"{}");
    }
    buf.push(b'\n');
}

pub fn hello(buf: &mut Vec<u8>, solver: &str) {
    line(
        buf,
        &HelloOut {
            kind: "hello",
            protocol: PROTOCOL_VERSION,
            castaway: crate::fingerprint::VERSION,
            solver,
        },
    );
}

pub fn ping(buf: &mut Vec<u8>, id: u64, problem: Option<&Problem>) {
    line(
        buf,
        &PingOut {
            kind: "ping",
            id,
            problem,
        },
    );
}

pub fn solve(buf: &mut Vec<u8>, id: u64, problem: &Problem, budget: WireBudget, seed: u64) {
    line(
        buf,
        &SolveOut {
            kind: "solve",
            id,
            problem,
            budget,
            seed: seed & SEED_MASK,
        },
    );
}

/// What the harness tells the planner about its budget with every answer.
#[derive(Debug, Clone, Copy)]
pub struct Spent {
    pub used: u64,
    pub left: Option<u64>,
    pub time_left_ms: Option<f64>,
}

/// The answer to an `evaluate`: the evaluator's verdict.
pub fn evaluation(buf: &mut Vec<u8>, id: u64, e: &Evaluation, spent: Spent) {
    line(
        buf,
        &EvaluationOut {
            kind: "evaluation",
            id,
            objective: Some(e.objective).filter(|j| j.is_finite()),
            feasible: Some(e.feasible),
            violation: e.violation.map(|v| ViolationOut {
                step: v.step,
                limit: v.kind,
            }),
            evaluations_used: spent.used,
            evaluations_left: spent.left,
            time_left_ms: spent.time_left_ms,
            error: None,
        },
    );
}

/// The answer to an `evaluate` that was not evaluated (budget spent, or
/// malformed controls); it costs nothing.
pub fn evaluation_refused(buf: &mut Vec<u8>, id: u64, error: &str, spent: Spent) {
    line(
        buf,
        &EvaluationOut {
            kind: "evaluation",
            id,
            objective: None,
            feasible: None,
            violation: None,
            evaluations_used: spent.used,
            evaluations_left: spent.left,
            time_left_ms: spent.time_left_ms,
            error: Some(error),
        },
    );
}

pub fn shutdown(buf: &mut Vec<u8>) {
    buf.extend_from_slice(b"{\"type\":\"shutdown\"}\n");
}

/// Any message from a planner: the union of the fields of `hello`, `pong`,
/// `evaluate` and `plan` (which of them must be present is checked per type).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Incoming {
    #[serde(rename = "type")]
    pub kind: String,
    #[serde(default)]
    pub id: Option<u64>,
    #[serde(default)]
    pub protocol: Option<u64>,
    #[serde(default)]
    pub name: Option<String>,
    #[serde(default)]
    pub controls: Option<Vec<Vec<f64>>>,
    #[serde(default)]
    pub status: Option<String>,
    #[serde(default)]
    pub objective: Option<f64>,
    #[serde(default)]
    pub nodes: Option<u64>,
    #[serde(default)]
    pub evaluations: Option<u64>,
    #[serde(default)]
    pub message: Option<String>,
}

/// At most this many characters of a planner's text are quoted in a reason.
const QUOTE_CHARS: usize = 120;

/// A planner's text as it may appear in a row or log: at most
/// [`QUOTE_CHARS`] characters, quoted and escaped (`"…\n…"`), so no control
/// character, quote or line break of the child reaches a CSV, JSON or report
/// unescaped.
pub fn quote(text: &str) -> String {
    let mut short: String = text.chars().take(QUOTE_CHARS).collect();
    if short.len() < text.len() {
        short.push('…');
    }
    format!("{short:?}")
}

/// [`quote`] of raw bytes (invalid UTF-8 shown as U+FFFD).
pub fn quote_bytes(bytes: &[u8]) -> String {
    let head = &bytes[..bytes.len().min(4 * QUOTE_CHARS)];
    let mut q = quote(&String::from_utf8_lossy(head));
    if head.len() < bytes.len() && !q.ends_with("…\"") {
        q.insert(q.len() - 1, '…');
    }
    q
}

/// Parses one line of a planner.
///
/// # Errors
/// Why the line is not a protocol message, with the line quoted.
pub fn parse(line: &[u8]) -> Result<Incoming, String> {
    serde_json::from_slice::<Incoming>(line).map_err(|e| {
        let hint = if contains(line, b"NaN") || contains(line, b"Infinity") {
            " (NaN and Infinity are not JSON numbers)"
        } else {
            ""
        };
        format!("not a protocol message: {e}{hint}: {}", quote_bytes(line))
    })
}

fn contains(hay: &[u8], needle: &[u8]) -> bool {
    hay.windows(needle.len()).any(|w| w == needle)
}

/// The controls of an `evaluate` or `plan`: `k` rows of 3 finite numbers.
///
/// # Errors
/// What is wrong with them.
pub fn controls(rows: &[Vec<f64>], k: usize) -> Result<Vec<Control>, String> {
    if rows.len() != k {
        return Err(format!("{} control(s), the horizon K is {k}", rows.len()));
    }
    let mut out = Vec::with_capacity(k);
    for (i, r) in rows.iter().enumerate() {
        let [ux, uy, uz] = r[..] else {
            return Err(format!(
                "control {i} has {} numbers, not 3 ([ux, uy, uz])",
                r.len()
            ));
        };
        out.push([ux, uy, uz]);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quotes_escape_control_characters_and_cut_long_text() {
        assert_eq!(quote("a\"b\nc\u{1b}"), "\"a\\\"b\\nc\\u{1b}\"");
        let long = "x".repeat(500);
        let q = quote(&long);
        assert!(q.chars().count() < 130 && q.ends_with("…\""), "{q}");
        let q = quote_bytes(&[b'{', 0xff, b'\n']);
        assert!(q.contains('\u{fffd}') && q.contains("\\n"), "{q}");
    }

    #[test]
    fn planner_lines_parse_strictly() {
        let m =
            parse(br#"{"type":"plan","id":3,"controls":[[1,2,3]],"status":"heuristic"}"#).unwrap();
        assert_eq!(m.kind, "plan");
        assert_eq!(m.id, Some(3));
        assert_eq!(
            controls(m.controls.as_deref().unwrap(), 1).unwrap(),
            vec![[1.0, 2.0, 3.0]]
        );
        let e = parse(br#"{"type":"plan","id":3,"controlz":[]}"#).unwrap_err();
        assert!(e.contains("unknown field"), "{e}");
        let e = parse(br#"{"type":"plan","id":3,"controls":[[NaN,0,0]]}"#).unwrap_err();
        assert!(e.contains("NaN and Infinity"), "{e}");
        assert!(parse(b"hello").is_err());
        assert!(controls(&[vec![1.0, 2.0]], 1)
            .unwrap_err()
            .contains("2 numbers"));
        assert!(controls(&[], 2).unwrap_err().contains("0 control(s)"));
    }

    #[test]
    fn seeds_fit_a_double() {
        let mut buf = Vec::new();
        let p = crate::problem::tests::sample_problem();
        let budget = WireBudget {
            time_limit_ms: None,
            max_evaluations: None,
        };
        solve(&mut buf, 1, &p, budget, u64::MAX);
        let v: serde_json::Value = serde_json::from_slice(&buf).unwrap();
        assert_eq!(v["seed"].as_u64(), Some(SEED_MASK));
        assert_eq!(v["budget"]["max_evaluations"], serde_json::Value::Null);
        assert_eq!(
            serde_json::from_value::<Problem>(v["problem"].clone()).unwrap(),
            p
        );
    }
}
