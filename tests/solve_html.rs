//! The `index.html` of `castaway solve` and of its budget study (issue 23):
//! rendered from the same report as `report.md`, so every table of the page
//! holds the rows of the markdown's table of the same place, cell for cell;
//! and a solver whose name holds markup, quotes, backticks, a backslash and
//! `|` (a label allows them, `Validator::label`) reaches the page as text
//! only, never as markup.
//!
//! The markdown tables are read as GFM reads them (cells split at `|` that is
//! not escaped, `\|` unescaped, then backslash escapes and code spans), the
//! page's tables with an XML parser (each `<table>` of the page is well-formed
//! XML), independently of the renderers under test.

#[path = "support/page_scripts.rs"]
mod page_scripts;
use page_scripts::without_scripts;
use std::path::{Path, PathBuf};

use castaway::budget_study::{run_study, write_study, StudyBudget};
use castaway::instances::load_dir;
use castaway::planners::SolverConfig;
use castaway::solve::{run, SolveOptions};

/// A label of every character class that could break out of a code span, a
/// table cell, an element or an attribute.
const HOSTILE: &str = "<script>alert(1)</script> \"q\" 'a' `b` a\\|b |x| **bold** é";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Two K = 3 instances of the library, in a folder of their own.
fn library() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for name in [
        "k3-c01-n01-dense-t0000-a00.json",
        "k3-c02-n03-sparse-t0010-a01.json",
    ] {
        std::fs::copy(
            root().join("scenarios/instances").join(name),
            dir.path().join(name),
        )
        .unwrap();
    }
    dir
}

/// A greedy solver named [`HOSTILE`], as a file in `dir`.
fn hostile_solver(dir: &Path) -> PathBuf {
    let path = dir.join("hostile.toml");
    let name = HOSTILE.replace('\\', "\\\\").replace('"', "\\\"");
    std::fs::write(
        &path,
        format!("name = \"{name}\"\n[backend.greedy]\nlevels = 3\n"),
    )
    .unwrap();
    assert_eq!(SolverConfig::from_file(&path).unwrap().name, HOSTILE);
    path
}

/// A table as text: its header, then its rows.
type TextTable = Vec<Vec<String>>;

/// The text a GFM table cell renders (escapes resolved, code spans' content).
fn cell_text(cell: &str) -> String {
    let s: Vec<char> = cell.trim().replace("\\|", "|").chars().collect();
    let mut out = String::new();
    let mut i = 0;
    while i < s.len() {
        if s[i] == '\\' && i + 1 < s.len() && s[i + 1].is_ascii_punctuation() {
            out.push(s[i + 1]);
            i += 2;
        } else if s[i] == '`' {
            let run = s[i..].iter().take_while(|&&c| c == '`').count();
            let body = i + run;
            let close = (body..s.len()).find(|&j| {
                s[j..].iter().take_while(|&&c| c == '`').count() == run
                    && (j == 0 || s[j - 1] != '`')
            });
            let Some(close) = close else {
                out.extend(&s[i..body]);
                i = body;
                continue;
            };
            let inner: String = s[body..close].iter().collect();
            let strip = inner.len() >= 2
                && inner.starts_with(' ')
                && inner.ends_with(' ')
                && !inner.trim().is_empty();
            out.push_str(if strip {
                &inner[1..inner.len() - 1]
            } else {
                &inner
            });
            i = close + run;
        } else {
            out.push(s[i]);
            i += 1;
        }
    }
    out
}

/// The cells of one markdown table line (split at unescaped `|`).
fn md_cells(line: &str) -> Vec<String> {
    let inner = line.trim().strip_prefix('|').unwrap();
    let chars: Vec<char> = inner.chars().collect();
    let (mut cells, mut cur) = (Vec::new(), String::new());
    let mut i = 0;
    while i < chars.len() {
        if chars[i] == '\\' && chars.get(i + 1) == Some(&'|') {
            cur.push_str("\\|");
            i += 2;
        } else if chars[i] == '|' {
            cells.push(cell_text(&std::mem::take(&mut cur)));
            i += 1;
        } else {
            cur.push(chars[i]);
            i += 1;
        }
    }
    assert!(cur.trim().is_empty(), "a row ends with `|`: {line}");
    cells
}

/// Every table of a markdown report, in order.
fn md_tables(md: &str) -> Vec<TextTable> {
    let mut tables: Vec<TextTable> = Vec::new();
    let mut in_table = false;
    for line in md.lines() {
        if !line.starts_with('|') {
            in_table = false;
            continue;
        }
        if !in_table {
            tables.push(Vec::new());
            in_table = true;
        }
        let cells = md_cells(line);
        if cells.iter().all(|c| c == "---") {
            continue;
        }
        tables.last_mut().unwrap().push(cells);
    }
    tables
}

/// Every `<table>` of a page, in order, read by an XML parser.
fn html_tables(html: &str) -> Vec<TextTable> {
    let mut tables = Vec::new();
    let mut rest = html;
    while let Some(start) = rest.find("<table") {
        let end = start + rest[start..].find("</table>").unwrap() + "</table>".len();
        let doc = roxmltree::Document::parse(&rest[start..end])
            .unwrap_or_else(|e| panic!("a table of the page is not well-formed: {e}"));
        let rows = doc
            .descendants()
            .filter(|n| n.has_tag_name("tr"))
            .map(|tr| {
                tr.children()
                    .filter(|c| c.has_tag_name("th") || c.has_tag_name("td"))
                    .map(|c| {
                        c.descendants()
                            .filter(|d| d.is_text())
                            .filter_map(|d| d.text())
                            .collect::<String>()
                    })
                    .collect()
            })
            .collect();
        tables.push(rows);
        rest = &rest[end..];
    }
    tables
}

/// The page's tables are the markdown's, cell for cell.
fn assert_same_tables(out: &Path, expected_tables: usize) {
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    let (m, h) = (md_tables(&md), html_tables(&html));
    assert_eq!(m.len(), expected_tables, "{md}");
    assert_eq!(h.len(), m.len(), "tables in index.html and report.md");
    for (i, (mt, ht)) in m.iter().zip(&h).enumerate() {
        assert!(mt.len() > 1, "table {i} of report.md has rows");
        assert_eq!(ht, mt, "table {i}");
    }
}

/// [`HOSTILE`] is on the page as text (a cell reads it exactly), and no tag
/// of the page holds any of it: the only script is the page's own.
fn assert_escaped(out: &Path) {
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    let tables = html_tables(&html);
    assert!(
        tables.iter().flatten().flatten().any(|c| c == HOSTILE),
        "a cell reads the name as written"
    );
    let (body, scripts) = without_scripts(&html);
    assert_eq!(scripts.code, 1, "the page's own script only");
    assert!(scripts.data >= 1, "the plots' data");
    assert!(!html.contains(HOSTILE));
    for tag in body
        .split('<')
        .skip(1)
        .map(|t| t.split('>').next().unwrap())
    {
        assert!(
            !tag.contains("alert") && !tag.contains("bold"),
            "markup from the name: <{tag}>"
        );
    }
}

#[test]
fn a_solve_page_holds_the_reports_tables_and_escapes_names() {
    let lib = library();
    let out = tempfile::tempdir().unwrap();
    let hostile = hostile_solver(lib.path());
    let opts = SolveOptions {
        instances: lib.path().to_path_buf(),
        solvers: vec![
            "greedy".into(),
            hostile.display().to_string(),
            "bnb".into(),
            "bnb-k5".into(),
        ],
        solvers_dir: root().join("solvers"),
        out: out.path().to_path_buf(),
        jobs: 1,
        shift_ms: 1.0,
        rerun: false,
        horizon: None,
        repeats: 1,
    };
    run(&opts).unwrap();
    // Environment, summary, wall time, gap, by horizon, paired ratios, statuses.
    assert_same_tables(out.path(), 7);
    assert_escaped(out.path());
    let html = std::fs::read_to_string(out.path().join("index.html")).unwrap();
    for file in ["performance_profile.svg", "time_distribution.svg"] {
        assert!(html.contains(&format!("<a href=\"{file}\">")), "{file}");
    }
    assert_eq!(html.matches("data:image/svg+xml;base64,").count(), 2);
}

#[test]
fn a_budget_study_page_holds_the_reports_tables_and_escapes_names() {
    let lib = library();
    let out = tempfile::tempdir().unwrap();
    let solvers = vec![
        SolverConfig::from_file(&hostile_solver(lib.path())).unwrap(),
        SolverConfig::resolve("bnb", &root().join("solvers")).unwrap(),
    ];
    let budgets = [StudyBudget::Evaluations(10), StudyBudget::Unlimited];
    let instances = load_dir(lib.path()).unwrap();
    let rows = run_study(&instances, &solvers, &budgets, 1).unwrap();
    write_study(
        out.path(),
        &rows,
        &budgets,
        "castaway solve --budgets 10,unlimited",
    )
    .unwrap();
    assert_same_tables(out.path(), 1);
    assert_escaped(out.path());
    let html = std::fs::read_to_string(out.path().join("index.html")).unwrap();
    assert_eq!(html.matches("data:image/svg+xml;base64,").count(), 2);
}
