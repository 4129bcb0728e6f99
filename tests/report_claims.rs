//! The "What this shows" of a real `castaway compare` says no more than its
//! numbers (docs/REPORTING.md, "Claims"): each test plants one misleading
//! case in a tiny comparison, checks from `runs.csv` that the plant took, and
//! checks the wording — a solver whose low covariance the fallback earned, a
//! scenario where every solver loses castaways, two identical solvers (not
//! significant), too few seeds — and that a solver name holding a backtick
//! and a `|` breaks neither its code spans nor the tables.

use std::collections::BTreeMap;
use std::fs;

#[path = "support/page_scripts.rs"]
mod page_scripts;
use page_scripts::without_scripts;
use std::path::{Path, PathBuf};
use std::process::Command;

const TINY: &str = r#"
name = "tiny"
[castaways]
count = 3
centre = [20.0, 20.0]
spread = 5.0
[fleet]
count = 2
placement_radius = 10.0
"#;

/// One drone, four castaways 300 m apart: every planner loses most of them.
const LOSE: &str = r#"
name = "lose"
[castaways]
positions = [[0.0, 0.0], [300.0, 0.0], [0.0, 300.0], [300.0, 300.0]]
[fleet]
count = 1
"#;

/// Greedy whose every other solve returns an error, so the fallback flies in
/// half of its solves; its name holds a backtick and a `|`.
const HALF: &str = r#"
name = "chaos`|half"
description = "greedy whose every other solve errors"
[backend.chaos]
error_every = 2
"#;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Runs `castaway compare` on `scenario` (TOML text) and returns the folder.
fn compare(dir: &Path, scenario: &str, solvers: &str, seeds: &str, steps: &str) -> PathBuf {
    let sc = dir.join("scenario.toml");
    fs::write(&sc, scenario).unwrap();
    fs::write(dir.join("half.toml"), HALF).unwrap();
    let out = dir.join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_castaway"))
        .current_dir(dir)
        .args([
            "compare",
            "--scenarios",
            sc.to_str().unwrap(),
            "--solvers",
            solvers,
            "--seeds",
            seeds,
            "--steps",
            steps,
            "--jobs",
            "2",
            "--solvers-dir",
            root().join("solvers").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

/// The rows of `runs.csv` per solver, as column → value.
fn rows(out: &Path) -> BTreeMap<String, Vec<BTreeMap<String, String>>> {
    let text = fs::read_to_string(out.join("runs.csv")).unwrap();
    let mut r = csv::Reader::from_reader(text.as_bytes());
    let header: Vec<String> = r.headers().unwrap().iter().map(str::to_string).collect();
    let mut by: BTreeMap<String, Vec<BTreeMap<String, String>>> = BTreeMap::new();
    for rec in r.records() {
        let row: BTreeMap<String, String> = header
            .iter()
            .cloned()
            .zip(rec.unwrap().iter().map(str::to_string))
            .collect();
        by.entry(row["solver"].clone()).or_default().push(row);
    }
    by
}

fn median(rows: &[BTreeMap<String, String>], col: &str) -> f64 {
    let mut v: Vec<f64> = rows.iter().map(|r| r[col].parse().unwrap()).collect();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

fn sum(rows: &[BTreeMap<String, String>], col: &str) -> u64 {
    rows.iter().map(|r| r[col].parse::<u64>().unwrap()).sum()
}

/// The "What this shows" section.
fn shows(out: &Path) -> String {
    let report = fs::read_to_string(out.join("report.md")).unwrap();
    let a = report
        .find("## What this shows")
        .expect("a What this shows section");
    let b = report[a..].find("\n## Environment").unwrap() + a;
    report[a..b].to_string()
}

/// Cells of a markdown table row: `|` not escaped as `\|` split it.
fn cells(line: &str) -> usize {
    line.replace("\\|", "").matches('|').count()
}

#[test]
fn a_solver_that_wins_only_through_fallbacks_is_not_called_best() {
    let dir = tempfile::tempdir().unwrap();
    let out = compare(dir.path(), TINY, "half.toml,greedy", "0..3", "40");
    let by = rows(&out);
    let (half, greedy) = (&by["chaos`|half"], &by["greedy"]);
    // The plant: the chaos solver has the lowest median, with the fallback
    // flying in more than 10 % of its solves; greedy loses castaways in most
    // of its missions.
    assert!(median(half, "avg_trace") < median(greedy, "avg_trace"));
    let (fallbacks, solves) = (sum(half, "fallbacks"), sum(half, "solves"));
    assert!(fallbacks * 10 > solves, "{fallbacks} of {solves}");
    assert!(
        greedy.iter().filter(|r| r["lost_final"] != "0").count() * 2 > greedy.len(),
        "greedy was meant to lose castaways in most missions"
    );
    let text = shows(&out);
    assert!(!text.contains("best ``chaos"), "{text}");
    assert!(
        text.contains(&format!(
            "lowest median avg tr(P): ``chaos`|half`` ({}), but the fallback flew instead of its plan in {fallbacks} of its {solves} solves",
            castaway::report::markdown::sig(median(half, "avg_trace"))
        )),
        "{text}"
    );
    assert!(text.contains("no solver qualifies as best"), "{text}");
    // Three seeds: too few to test, and said so (not "not significant").
    assert!(
        text.contains("fewer than 5 paired seeds, not tested: `greedy` (3)"),
        "{text}"
    );
    assert!(!text.contains("not significant"), "{text}");
    // Every table row has as many cells as its header.
    let report = fs::read_to_string(out.join("report.md")).unwrap();
    let mut header = None;
    for line in report.lines() {
        if !line.starts_with('|') {
            header = None;
            continue;
        }
        let n = cells(line);
        match header {
            None => header = Some(n),
            Some(h) => assert_eq!(n, h, "row `{line}` of a table with {h} separators"),
        }
    }
    assert!(report.contains("| ``chaos`\\|half`` | 3 |"), "{report}");
}

#[test]
fn when_every_solver_loses_castaways_none_is_best() {
    let dir = tempfile::tempdir().unwrap();
    let out = compare(dir.path(), LOSE, "greedy,centroid", "0..5", "40");
    for (solver, r) in rows(&out) {
        let lost = r.iter().filter(|r| r["lost_final"] != "0").count();
        assert!(lost * 2 > r.len(), "the plant: {solver} lost in {lost}");
    }
    let text = shows(&out);
    assert!(!text.contains("best `"), "{text}");
    assert!(
        text.contains("every solver lost castaways in most missions (`greedy` 5 of 5, `centroid` 5 of 5 ended with a lost castaway), so no solver is best"),
        "{text}"
    );
    assert!(text.contains("fewest target-steps lost: `"), "{text}");
    // A significant ratio between two losing solvers is not a win.
    if text.contains("lower avg tr(P) than") || text.contains("higher avg tr(P) than") {
        assert!(
            text.contains("lost castaways in most missions, so the ratio measures the losses"),
            "{text}"
        );
    }
}

#[test]
fn identical_solvers_are_tied_and_not_significantly_apart() {
    let dir = tempfile::tempdir().unwrap();
    let out = compare(dir.path(), TINY, "bnb,exhaustive", "0..5", "40");
    let by = rows(&out);
    assert_eq!(
        median(&by["bnb"], "avg_trace"),
        median(&by["exhaustive"], "avg_trace")
    );
    let text = shows(&out);
    assert!(
        text.contains("best `bnb`, `exhaustive` (tied, median avg tr(P) "),
        "{text}"
    );
    assert!(
        text.contains("not significant at 95 % (the interval of the ratio to `bnb` holds 1): `exhaustive` (1.000 [1.000, 1.000])"),
        "{text}"
    );
    assert!(!text.contains("fewer than 5 paired seeds"), "{text}");
}

/// A scenario and a solver whose names and descriptions are markup, quotes,
/// backticks, a `|` and non-ASCII (labels allow all of them).
const HOSTILE: &str = "<script>alert(1)</script> \"q\" 'a' `b` | é漢";

/// The text a markdown table cell renders: code spans (closed by a backtick
/// run of their opening length, one padding space stripped from each end)
/// and backslash escapes of ASCII punctuation resolved, `**` dropped.
fn md_cell_text(cell: &str) -> String {
    let c: Vec<char> = cell.chars().collect();
    let mut out = String::new();
    let mut i = 0;
    while i < c.len() {
        if c[i] == '\\' && i + 1 < c.len() && c[i + 1].is_ascii_punctuation() {
            out.push(c[i + 1]);
            i += 2;
        } else if c[i] == '`' {
            let run = c[i..].iter().take_while(|&&x| x == '`').count();
            let mut j = i + run;
            let mut close = None;
            while j < c.len() {
                let n = c[j..].iter().take_while(|&&x| x == '`').count();
                if n == run {
                    close = Some(j);
                    break;
                }
                j += n.max(1);
            }
            match close {
                Some(j) => {
                    let inner: String = c[i + run..j].iter().collect();
                    let inner = match inner.strip_prefix(' ').and_then(|x| x.strip_suffix(' ')) {
                        Some(x) if !inner.trim().is_empty() => x.to_string(),
                        _ => inner,
                    };
                    out.push_str(&inner);
                    i = j + run;
                }
                None => {
                    out.extend(&c[i..i + run]);
                    i += run;
                }
            }
        } else if c[i] == '*' && c.get(i + 1) == Some(&'*') {
            i += 2;
        } else {
            out.push(c[i]);
            i += 1;
        }
    }
    out
}

/// The tables of a markdown report: rows of rendered cell texts (the
/// separator row left out). A GFM row splits at every `|` not escaped by a
/// backslash, code spans included, and `\|` is a `|` of the cell.
fn md_tables(md: &str) -> Vec<Vec<Vec<String>>> {
    let mut tables: Vec<Vec<Vec<String>>> = Vec::new();
    let mut open = false;
    for line in md.lines() {
        if !line.starts_with('|') {
            open = false;
            continue;
        }
        if line.starts_with("|---") {
            continue;
        }
        let mut cells = Vec::new();
        let mut cur = String::new();
        let mut chars = line[1..].chars().peekable();
        while let Some(ch) = chars.next() {
            match ch {
                '\\' if chars.peek() == Some(&'|') => {
                    cur.push('|');
                    chars.next();
                }
                '\\' => {
                    cur.push('\\');
                    if let Some(n) = chars.next() {
                        cur.push(n);
                    }
                }
                '|' => cells.push(md_cell_text(std::mem::take(&mut cur).trim())),
                c => cur.push(c),
            }
        }
        if !open {
            tables.push(Vec::new());
            open = true;
        }
        tables.last_mut().unwrap().push(cells);
    }
    tables
}

/// `&lt;` and friends back to characters.
fn unescape(s: &str) -> String {
    s.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&#39;", "'")
        .replace("&amp;", "&")
}

/// The tables of an `index.html` (`<table class="data">`): rows of cell
/// texts, tags dropped, entities resolved.
fn html_tables(html: &str) -> Vec<Vec<Vec<String>>> {
    let mut tables = Vec::new();
    for part in html.split("<table class=\"data\"").skip(1) {
        let body = &part[..part.find("</table>").unwrap()];
        let mut rows = Vec::new();
        for tr in body.split("<tr>").skip(1) {
            let tr = &tr[..tr.find("</tr>").unwrap()];
            let mut cells = Vec::new();
            for cell in tr.split("<t").skip(1) {
                let start = cell.find('>').unwrap() + 1;
                let end = cell.rfind("</t").unwrap();
                let inner = &cell[start..end];
                let mut text = String::new();
                let mut in_tag = false;
                for ch in inner.chars() {
                    match ch {
                        '<' => in_tag = true,
                        '>' if in_tag => in_tag = false,
                        c if !in_tag => text.push(c),
                        _ => {}
                    }
                }
                cells.push(unescape(&text));
            }
            rows.push(cells);
        }
        tables.push(rows);
    }
    tables
}

#[test]
fn a_compare_page_holds_the_report_tables_and_shows_hostile_names_as_text() {
    let dir = tempfile::tempdir().unwrap();
    let evil = format!(
        "name = {HOSTILE:?}\ndescription = \"<img src=x onerror=alert(2)> ** | é\"\n[backend.greedy]\n"
    );
    fs::write(dir.path().join("evil.toml"), evil).unwrap();
    let scenario = TINY.replace("name = \"tiny\"", &format!("name = {HOSTILE:?}"));
    let out = compare(
        dir.path(),
        &scenario,
        "greedy,half.toml,evil.toml",
        "0..2",
        "20",
    );
    let md = fs::read_to_string(out.join("report.md")).unwrap();
    let html = fs::read_to_string(out.join("index.html")).unwrap();
    // The same tables, row for row and cell for cell.
    let (from_md, from_html) = (md_tables(&md), html_tables(&html));
    assert!(from_md.len() >= 5, "{} tables in report.md", from_md.len());
    assert_eq!(
        from_md.len(),
        from_html.len(),
        "tables in report.md and index.html"
    );
    for (t, (a, b)) in from_md.iter().zip(&from_html).enumerate() {
        assert_eq!(a, b, "table {t}");
    }
    // The hostile names are cells of the tables, as written.
    let names: Vec<&String> = from_html.iter().flatten().flatten().collect();
    assert!(names.iter().any(|c| *c == HOSTILE), "{names:?}");
    assert!(names.iter().any(|c| *c == "chaos`|half"), "{names:?}");
    // Only the page's own scripts (its code, the replays' code, and data
    // elements whose JSON holds no `<`), and nothing from the data as markup.
    let (page, scripts) = without_scripts(&html);
    assert!(scripts.code >= 1, "the page's script");
    assert!(scripts.data >= 4, "the charts' and replays' data");
    for raw in ["<script", "<img src=x", "\"q\"", "'a'"] {
        assert!(!page.contains(raw), "`{raw}` in the page as written");
    }
    assert!(
        page.contains("&lt;script&gt;alert(1)&lt;/script&gt; &quot;q&quot; &#39;a&#39; `b` | é漢")
    );
    assert!(page.contains("&lt;img src=x onerror=alert(2)&gt;"));
}
