//! The module layering of `src/` (README, "Layout"): every top-level module
//! (`src/NAME.rs` or `src/NAME/`) sits in one layer of [`LAYERS`], and a
//! module imports (`crate::NAME…` in code, tests included; comments, strings
//! and doc links do not count) only modules of its own layer or of a lower
//! one, never a higher one, and the imports form no cycle.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The layers, bottom first. A module may import the modules of its layer
/// and of the layers below it.
const LAYERS: &[(&str, &[&str])] = &[
    ("errors", &["error"]),
    (
        "foundation",
        &[
            "rng",
            "fingerprint",
            "progress",
            "files",
            "clock",
            "cells",
            "diff",
            "environment",
        ],
    ),
    ("physical models", &["model"]),
    (
        "estimation and scoring helpers",
        &["estimate", "cluster", "gospa", "mot"],
    ),
    ("scenario files", &["scenario"]),
    ("the MPC problem", &["problem"]),
    ("planners", &["planners"]),
    ("plan verdicts and mission metrics", &["verdict", "metrics"]),
    ("closed-loop simulation", &["sim"]),
    ("plots", &["report"]),
    ("mission output", &["output"]),
    (
        "frozen instances and experiments",
        &["instances", "experiment"],
    ),
    ("budget study", &["budget_study"]),
    ("solve", &["solve"]),
    ("command line", &["cli"]),
];

/// One import of a module by another: `from` names `to` at `file:line`.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
struct Import {
    from: String,
    to: String,
    file: String,
    line: usize,
}

/// The source with comments, string literals and character literals blanked
/// out (line breaks kept, so line numbers stay right).
fn code_only(src: &str) -> String {
    let c: Vec<char> = src.chars().collect();
    let mut out = String::with_capacity(src.len());
    let keep_lines = |out: &mut String, s: &[char]| {
        for ch in s {
            out.push(if *ch == '\n' { '\n' } else { ' ' });
        }
    };
    let mut i = 0;
    while i < c.len() {
        let rest = &c[i..];
        if rest.starts_with(&['/', '/']) {
            let end = rest.iter().position(|&ch| ch == '\n').unwrap_or(rest.len());
            keep_lines(&mut out, &rest[..end]);
            i += end;
        } else if rest.starts_with(&['/', '*']) {
            // Block comments nest.
            let (mut depth, mut j) = (0usize, 0usize);
            while j < rest.len() {
                if rest[j..].starts_with(&['/', '*']) {
                    depth += 1;
                    j += 2;
                } else if rest[j..].starts_with(&['*', '/']) {
                    depth -= 1;
                    j += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    j += 1;
                }
            }
            keep_lines(&mut out, &rest[..j.min(rest.len())]);
            i += j;
        } else if rest[0] == 'r'
            && (i == 0
                || !is_ident(c[i - 1])
                || (c[i - 1] == 'b' && (i == 1 || !is_ident(c[i - 2]))))
            && rest.len() > 1
            && (rest[1] == '"' || rest[1] == '#')
        {
            // A raw string r"…" or r#"…"#, or a raw identifier r#name.
            let hashes = rest[1..].iter().take_while(|&&ch| ch == '#').count();
            if rest.get(1 + hashes) != Some(&'"') {
                out.push(rest[0]);
                i += 1;
                continue;
            }
            let mut j = 2 + hashes;
            while j < rest.len() {
                if rest[j] == '"'
                    && rest[j + 1..]
                        .iter()
                        .take(hashes)
                        .filter(|&&h| h == '#')
                        .count()
                        == hashes
                {
                    j += 1 + hashes;
                    break;
                }
                j += 1;
            }
            keep_lines(&mut out, &rest[..j.min(rest.len())]);
            i += j;
        } else if rest[0] == '"' {
            let mut j = 1;
            while j < rest.len() && rest[j] != '"' {
                j += if rest[j] == '\\' { 2 } else { 1 };
            }
            let end = (j + 1).min(rest.len());
            keep_lines(&mut out, &rest[..end]);
            i += end;
        } else if rest[0] == '\'' {
            // A character literal ('x', '\n', '\u{..}'), else a lifetime.
            let len = if rest.get(1) == Some(&'\\') {
                rest[2..].iter().position(|&ch| ch == '\'').map(|p| p + 3)
            } else if rest.get(2) == Some(&'\'') {
                Some(3)
            } else {
                None
            };
            match len {
                Some(n) => {
                    keep_lines(&mut out, &rest[..n.min(rest.len())]);
                    i += n;
                }
                None => {
                    out.push('\'');
                    i += 1;
                }
            }
        } else {
            out.push(rest[0]);
            i += 1;
        }
    }
    out
}

fn is_ident(ch: char) -> bool {
    ch.is_alphanumeric() || ch == '_'
}

/// The top-level modules a source names through `crate::`, with their lines:
/// `crate::a::…` names `a`; `use crate::{a::X, b}` names `a` and `b`.
fn named_modules(src: &str) -> Vec<(String, usize)> {
    let code = code_only(src);
    let c: Vec<char> = code.chars().collect();
    let line_of = |pos: usize| c[..pos].iter().filter(|&&ch| ch == '\n').count() + 1;
    let skip_ws = |mut j: usize| {
        while j < c.len() && c[j].is_whitespace() {
            j += 1;
        }
        j
    };
    let ident_at = |j: usize| -> (String, usize) {
        let mut k = j;
        while k < c.len() && is_ident(c[k]) {
            k += 1;
        }
        (c[j..k].iter().collect(), k)
    };
    let mut found = Vec::new();
    let mut i = 0;
    while i + 5 <= c.len() {
        let starts_word = i == 0 || !(is_ident(c[i - 1]) || c[i - 1] == '$');
        if !(starts_word && c[i..i + 5] == ['c', 'r', 'a', 't', 'e']) {
            i += 1;
            continue;
        }
        let mut j = skip_ws(i + 5);
        if !(c.get(j) == Some(&':') && c.get(j + 1) == Some(&':')) {
            i += 5;
            continue;
        }
        j = skip_ws(j + 2);
        if c.get(j) == Some(&'{') {
            // A group: the first segment of each top-level entry.
            let mut depth = 0usize;
            let mut expect_name = true;
            let mut k = j;
            while k < c.len() {
                match c[k] {
                    '{' => {
                        depth += 1;
                        if depth == 1 {
                            expect_name = true;
                        }
                    }
                    '}' => {
                        depth -= 1;
                        if depth == 0 {
                            break;
                        }
                    }
                    ',' if depth == 1 => expect_name = true,
                    ch if depth == 1 && expect_name && is_ident(ch) => {
                        let (name, end) = ident_at(k);
                        found.push((name, line_of(k)));
                        expect_name = false;
                        k = end;
                        continue;
                    }
                    _ => {}
                }
                k += 1;
            }
            i = k;
        } else {
            let (name, end) = ident_at(j);
            if !name.is_empty() {
                found.push((name, line_of(j)));
            }
            i = end.max(i + 5);
        }
    }
    found
}

/// The top-level module of a file under `src/` (`None` for the crate roots).
fn module_of(relative: &Path) -> Option<String> {
    let mut parts = relative.components();
    let first = parts.next()?.as_os_str().to_str()?.to_string();
    if parts.next().is_some() {
        return Some(first);
    }
    let stem = first.strip_suffix(".rs")?;
    (stem != "lib" && stem != "main").then(|| stem.to_string())
}

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .collect();
    entries.sort();
    for path in entries {
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|x| x == "rs") {
            out.push(path);
        }
    }
}

/// Every import between two different top-level modules, from sources given
/// as (path relative to `src/`, text), and the set of modules.
fn imports_of(sources: &[(String, String)]) -> (BTreeSet<String>, Vec<Import>) {
    let mut modules = BTreeSet::new();
    let mut imports = Vec::new();
    for (rel, text) in sources {
        let Some(from) = module_of(Path::new(rel)) else {
            continue;
        };
        modules.insert(from.clone());
        for (to, line) in named_modules(text) {
            if to != from {
                imports.push(Import {
                    from: from.clone(),
                    to,
                    file: format!("src/{rel}"),
                    line,
                });
            }
        }
    }
    (modules, imports)
}

/// The layering violations of a set of sources under [`LAYERS`]-style
/// `layers`: modules in no layer (or in two), imports of a higher layer, and
/// cycles. Empty when the layering holds.
fn violations(sources: &[(String, String)], layers: &[(&str, &[&str])]) -> Vec<String> {
    let (modules, imports) = imports_of(sources);
    let mut layer_of: BTreeMap<&str, usize> = BTreeMap::new();
    let mut problems = Vec::new();
    for (i, (_, members)) in layers.iter().enumerate() {
        for m in *members {
            if layer_of.insert(m, i).is_some() {
                problems.push(format!("module `{m}` is listed in two layers"));
            }
        }
    }
    for m in &modules {
        if !layer_of.contains_key(m.as_str()) {
            problems.push(format!(
                "module `{m}` is in no layer: add it to LAYERS (tests/layering.rs) and the README's layout"
            ));
        }
    }
    let mut graph: BTreeMap<&str, BTreeSet<&str>> = BTreeMap::new();
    for imp in &imports {
        // A module in no layer is reported above; a `crate::` name that is
        // no module (a root macro or re-export) has no layer either.
        let (Some(&from_layer), Some(&to_layer)) = (
            layer_of.get(imp.from.as_str()),
            layer_of.get(imp.to.as_str()),
        ) else {
            continue;
        };
        if to_layer > from_layer {
            problems.push(format!(
                "{}:{}: `{}` (layer \"{}\") imports `{}` of the higher layer \"{}\"",
                imp.file, imp.line, imp.from, layers[from_layer].0, imp.to, layers[to_layer].0
            ));
        }
        graph.entry(&imp.from).or_default().insert(&imp.to);
    }
    if let Some(cycle) = find_cycle(&graph) {
        let at: Vec<String> = cycle
            .windows(2)
            .map(|w| {
                let imp = imports
                    .iter()
                    .find(|i| i.from == w[0] && i.to == w[1])
                    .expect("an edge of the cycle");
                format!("{} → {} ({}:{})", w[0], w[1], imp.file, imp.line)
            })
            .collect();
        problems.push(format!("import cycle: {}", at.join(", ")));
    }
    problems
}

/// A cycle of the graph as a closed walk `[a, b, …, a]`, if there is one.
fn find_cycle<'a>(graph: &BTreeMap<&'a str, BTreeSet<&'a str>>) -> Option<Vec<&'a str>> {
    // Depth-first search; 0 unseen, 1 on the stack, 2 done.
    fn visit<'a>(
        node: &'a str,
        graph: &BTreeMap<&'a str, BTreeSet<&'a str>>,
        state: &mut BTreeMap<&'a str, u8>,
        stack: &mut Vec<&'a str>,
    ) -> Option<Vec<&'a str>> {
        state.insert(node, 1);
        stack.push(node);
        for &next in graph.get(node).into_iter().flatten() {
            match state.get(next).copied().unwrap_or(0) {
                1 => {
                    let start = stack.iter().position(|&n| n == next).expect("on the stack");
                    let mut cycle = stack[start..].to_vec();
                    cycle.push(next);
                    return Some(cycle);
                }
                0 => {
                    if let Some(c) = visit(next, graph, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(node, 2);
        None
    }
    let mut state = BTreeMap::new();
    for &node in graph.keys() {
        if state.get(node).copied().unwrap_or(0) == 0 {
            if let Some(c) = visit(node, graph, &mut state, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

fn crate_sources() -> Vec<(String, String)> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files
        .iter()
        .map(|p| {
            let rel = p.strip_prefix(&src).expect("under src/");
            let rel = rel
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect::<Vec<_>>()
                .join("/");
            (rel, std::fs::read_to_string(p).expect("readable source"))
        })
        .collect()
}

#[test]
fn modules_import_only_their_own_and_lower_layers_without_cycles() {
    let sources = crate_sources();
    assert!(sources.len() > 20, "found only {} sources", sources.len());
    let problems = violations(&sources, LAYERS);
    assert!(
        problems.is_empty(),
        "layering of src/:\n{}",
        problems.join("\n")
    );
}

#[test]
fn every_layer_module_exists() {
    let (modules, imports) = imports_of(&crate_sources());
    for (_, members) in LAYERS {
        for m in *members {
            assert!(
                modules.contains(*m),
                "LAYERS lists `{m}`, which is no module of src/"
            );
        }
    }
    // The scan sees the imports it is meant to see.
    assert!(imports.iter().any(|i| i.from == "cli" && i.to == "solve"));
    assert!(imports.iter().any(|i| i.from == "sim" && i.to == "metrics"));
}

fn sources(files: &[(&str, &str)]) -> Vec<(String, String)> {
    files
        .iter()
        .map(|(p, t)| (p.to_string(), t.to_string()))
        .collect()
}

const TOY_LAYERS: &[(&str, &[&str])] = &[("low", &["a", "b"]), ("high", &["c"])];

#[test]
fn the_check_finds_a_cycle_between_peers() {
    let problems = violations(
        &sources(&[
            ("a.rs", "use crate::b::X;\n"),
            ("b/mod.rs", "pub mod x;\n"),
            ("b/x.rs", "fn f() { crate::a::g(); }\n"),
            ("c.rs", "use crate::{a::Y, b};\n"),
        ]),
        TOY_LAYERS,
    );
    assert_eq!(problems.len(), 1, "{problems:?}");
    assert!(
        problems[0].starts_with("import cycle: a → b (src/a.rs:1), b → a (src/b/x.rs:1)"),
        "{problems:?}"
    );
}

#[test]
fn the_check_finds_an_import_of_a_higher_layer() {
    let problems = violations(
        &sources(&[
            ("a.rs", "\n\nuse crate::{\n    b::X,\n    c::{Y, Z},\n};\n"),
            ("b.rs", ""),
            ("c.rs", "use crate::a;\n"),
        ]),
        TOY_LAYERS,
    );
    assert!(
        problems.contains(
            &"src/a.rs:5: `a` (layer \"low\") imports `c` of the higher layer \"high\"".to_string()
        ),
        "{problems:?}"
    );
    // a → c → a is also a cycle.
    assert!(
        problems
            .iter()
            .any(|p| p.starts_with("import cycle: a → c")),
        "{problems:?}"
    );
}

#[test]
fn the_check_finds_a_module_in_no_layer() {
    let problems = violations(&sources(&[("a.rs", ""), ("d.rs", "")]), TOY_LAYERS);
    assert_eq!(problems.len(), 1, "{problems:?}");
    assert!(
        problems[0].contains("module `d` is in no layer"),
        "{problems:?}"
    );
}

#[test]
fn comments_strings_and_doc_links_are_not_imports() {
    let text = r####"
        //! See [`crate::c::Thing`].
        /* crate::c::x /* nested crate::c */ crate::c */
        const S: &str = "crate::c::y";
        const R: &str = r#"crate::c::z "quoted""#;
        const Q: char = '"';
        fn f<'a>(x: &'a str) -> &'a str { x } // crate::c
        use crate::b::Used;
    "####;
    let names: Vec<String> = named_modules(text).into_iter().map(|(n, _)| n).collect();
    assert_eq!(names, vec!["b".to_string()]);
    // Crate roots are no module; a file in a folder belongs to the folder's module.
    assert_eq!(module_of(Path::new("lib.rs")), None);
    assert_eq!(module_of(Path::new("main.rs")), None);
    assert_eq!(
        module_of(Path::new("planners/bnb.rs")),
        Some("planners".into())
    );
    assert_eq!(module_of(Path::new("sim.rs")), Some("sim".into()));
}
