//! Baseline comparison of the CI gate (`benches/gate`, REPORTING.md
//! "Regression gates on noisy machines").
//!
//! A table is a CSV file with a header; the first `key_columns` columns name
//! a row (`backend,case` or `benchmark`), the others are values. Two policies:
//!
//! - [`Policy::Exact`] (deterministic work counts): any change of any value
//!   fails, a rise as a regression, a fall as a change the baseline must
//!   record (a stale baseline would hide a later regression of the same size).
//! - [`Policy::Tolerance`] (instruction counts): a value above
//!   `baseline · (1 + pct/100)` fails; a value below `baseline · (1 − pct/100)`
//!   passes with a note to refresh the baseline (instruction counts also move
//!   with the toolchain, so only a slowdown fails).
//!
//! Under both, a baseline row missing from the current table fails (unless the
//! comparison is `partial`, for a filtered run), and so does a current row the
//! baseline does not have: every benchmark is gated.

#![allow(dead_code)] // the gate tool and tests/gate.rs use different parts

use std::collections::BTreeMap;
use std::fmt::Write as _;

/// How values are compared.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Policy {
    Exact,
    /// Allowed rise in percent.
    Tolerance(f64),
}

/// A parsed CSV table: header and rows by key.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub key_header: Vec<String>,
    pub value_header: Vec<String>,
    pub rows: BTreeMap<String, Vec<String>>,
}

/// Parses CSV text (no quoting: keys and values hold no commas).
///
/// # Errors
/// An empty text, a row of the wrong width, a repeated key.
pub fn parse_table(text: &str, key_columns: usize, source: &str) -> Result<Table, String> {
    let mut lines = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'));
    let header: Vec<String> = lines
        .next()
        .ok_or_else(|| format!("{source}: empty table"))?
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    if header.len() <= key_columns {
        return Err(format!(
            "{source}: header has {} columns, need more than {key_columns}",
            header.len()
        ));
    }
    let mut rows = BTreeMap::new();
    for (i, line) in lines.enumerate() {
        let cells: Vec<String> = line.split(',').map(|s| s.trim().to_string()).collect();
        if cells.len() != header.len() {
            return Err(format!(
                "{source}: data row {} has {} columns, the header {}",
                i + 1,
                cells.len(),
                header.len()
            ));
        }
        let key = cells[..key_columns].join("/");
        if rows
            .insert(key.clone(), cells[key_columns..].to_vec())
            .is_some()
        {
            return Err(format!("{source}: row `{key}` appears twice"));
        }
    }
    Ok(Table {
        key_header: header[..key_columns].to_vec(),
        value_header: header[key_columns..].to_vec(),
        rows,
    })
}

/// The outcome of one comparison.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Report {
    /// One line per row (and per failure), for the log.
    pub text: String,
    /// Human-readable failures: which row, which value, by how much.
    pub failures: Vec<String>,
    /// Rows that improved beyond the tolerance (baseline worth refreshing).
    pub notes: Vec<String>,
}

impl Report {
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }
}

fn pct(base: f64, cur: f64) -> f64 {
    if base == 0.0 {
        if cur == 0.0 {
            0.0
        } else {
            f64::INFINITY
        }
    } else {
        (cur - base) / base * 100.0
    }
}

/// Compares `current` with `baseline` under `policy`. With `partial`, baseline
/// rows absent from `current` are skipped (a filtered run).
pub fn compare(baseline: &Table, current: &Table, policy: Policy, partial: bool) -> Report {
    let mut r = Report::default();
    if baseline.value_header != current.value_header || baseline.key_header != current.key_header {
        r.failures.push(format!(
            "columns differ: baseline {:?}{:?}, current {:?}{:?}",
            baseline.key_header, baseline.value_header, current.key_header, current.value_header
        ));
        return r;
    }
    for (key, base) in &baseline.rows {
        let Some(cur) = current.rows.get(key) else {
            if !partial {
                r.failures
                    .push(format!("{key}: in the baseline but not measured"));
            }
            continue;
        };
        let mut row_state = "ok";
        let mut details = Vec::new();
        for ((name, b), c) in baseline.value_header.iter().zip(base).zip(cur) {
            if b == c {
                details.push(format!("{name} {c}"));
                continue;
            }
            match (b.parse::<f64>(), c.parse::<f64>()) {
                (Ok(bv), Ok(cv)) => {
                    let d = pct(bv, cv);
                    let change = format!("{name} {b} -> {c} ({d:+.3} %)");
                    match policy {
                        Policy::Exact => {
                            let what = if cv > bv { "REGRESSED" } else { "CHANGED" };
                            r.failures.push(format!("{key}: {what}: {change}"));
                            row_state = what;
                        }
                        Policy::Tolerance(tol) if d > tol => {
                            r.failures
                                .push(format!("{key}: REGRESSED: {change}, tolerance +{tol} %"));
                            row_state = "REGRESSED";
                        }
                        Policy::Tolerance(tol) if d < -tol => {
                            r.notes.push(format!(
                                "{key}: improved beyond the tolerance: {change}; \
                                 refresh the baseline (benches/gate --refresh)"
                            ));
                            if row_state == "ok" {
                                row_state = "improved";
                            }
                        }
                        Policy::Tolerance(_) => {}
                    }
                    details.push(change);
                }
                _ => {
                    r.failures
                        .push(format!("{key}: CHANGED: {name} {b} -> {c}"));
                    row_state = "CHANGED";
                    details.push(format!("{name} {b} -> {c}"));
                }
            }
        }
        let _ = writeln!(r.text, "  {row_state:<9} {key}: {}", details.join(", "));
    }
    for key in current.rows.keys() {
        if !baseline.rows.contains_key(key) {
            r.failures.push(format!(
                "{key}: measured but not in the baseline (benches/gate --refresh records it)"
            ));
        }
    }
    r
}
