//! The HTML pages in a real browser (issue 23): headless Chromium opens each
//! page from disk, runs its script, and the tests assert on the rendered DOM
//! (`--dump-dom`) and on the console (`--enable-logging=stderr`): the script
//! ran (`<body data-ready="1">`), tables hold their rows, sorting and
//! filtering change them, no console message, nothing injected by a hostile
//! name. A screenshot of each page is written under
//! `target/tmp/browser-screenshots/` for a person to look at.
//!
//! Chromium is `$CASTAWAY_CHROMIUM`, else `chromium` on `PATH` (Debian's
//! package, installed by `.ci/run`). Without it the tests pass with a note,
//! unless `CASTAWAY_REQUIRE_BROWSER=1` (CI), where they fail.

use std::path::{Path, PathBuf};
use std::process::Command;

use castaway::report::document::{Document, Table};
use castaway::report::html::{page, Extras};
use castaway::report::markdown::{md_code, md_text};

/// The browser, or `None` (with a note) when it is missing and not required.
fn chromium() -> Option<PathBuf> {
    let exe = std::env::var_os("CASTAWAY_CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("chromium"));
    let found = Command::new(&exe)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if found {
        return Some(exe);
    }
    assert!(
        std::env::var("CASTAWAY_REQUIRE_BROWSER").as_deref() != Ok("1"),
        "CASTAWAY_REQUIRE_BROWSER=1 but {} does not run",
        exe.display()
    );
    eprintln!(
        "browser tests skipped: no {} (apt-get install chromium)",
        exe.display()
    );
    None
}

/// What the browser made of a page.
struct Rendered {
    dom: String,
    console: Vec<String>,
}

fn chromium_args(profile: &Path) -> Vec<String> {
    vec![
        "--headless".into(),
        "--no-sandbox".into(),
        "--disable-gpu".into(),
        "--no-first-run".into(),
        "--disable-extensions".into(),
        format!("--user-data-dir={}", profile.display()),
        "--enable-logging=stderr".into(),
        "--v=0".into(),
        "--virtual-time-budget=5000".into(),
    ]
}

/// Opens `file#hash` and returns the DOM after its script ran and the
/// console messages.
fn render(exe: &Path, file: &Path, hash: &str) -> Rendered {
    let profile = tempfile::tempdir().unwrap();
    let out = Command::new(exe)
        .args(chromium_args(profile.path()))
        .arg("--dump-dom")
        .arg(format!("file://{}#{hash}", file.display()))
        .output()
        .expect("chromium runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    Rendered {
        dom: String::from_utf8_lossy(&out.stdout).into_owned(),
        console: stderr
            .lines()
            .filter(|l| l.contains(":CONSOLE"))
            .map(str::to_string)
            .collect(),
    }
}

/// Writes a screenshot of `file` as `target/tmp/browser-screenshots/<name>.png`.
fn screenshot(exe: &Path, file: &Path, name: &str) {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("browser-screenshots");
    std::fs::create_dir_all(&dir).unwrap();
    let profile = tempfile::tempdir().unwrap();
    let png = dir.join(format!("{name}.png"));
    let ok = Command::new(exe)
        .args(chromium_args(profile.path()))
        .arg("--window-size=1280,1600")
        .arg("--hide-scrollbars")
        .arg(format!("--screenshot={}", png.display()))
        .arg(format!("file://{}", file.display()))
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(ok && png.exists(), "no screenshot of {}", file.display());
}

/// The text of the first cell of each body row of table `index`, in order,
/// skipping rows the filter hid.
fn first_cells(dom: &str, index: usize) -> Vec<String> {
    let start = dom
        .find(&format!("id=\"table-{index}\""))
        .unwrap_or_else(|| panic!("no table {index} in the page"));
    let body = &dom[start..];
    let body = &body[body.find("<tbody>").unwrap()..body.find("</tbody>").unwrap()];
    body.split("<tr")
        .skip(1)
        .filter(|r| !r.contains("display: none"))
        .filter_map(|r| {
            let cell = r.split("<td>").nth(1)?;
            Some(strip_tags(cell.split("</td>").next()?))
        })
        .collect()
}

fn strip_tags(html: &str) -> String {
    let mut out = String::new();
    let mut inside = false;
    for c in html.chars() {
        match c {
            '<' => inside = true,
            '>' => inside = false,
            c if !inside => out.push(c),
            _ => {}
        }
    }
    out.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&#39;", "'")
        .replace("&amp;", "&")
}

/// Drives `page` (a file of `folder`) as a person would, from a page beside
/// it that holds it in a frame: once the page's script ran, `actions` (the
/// body of a JavaScript function of the frame's `document` `d`, returning a
/// value) clicks, points and reads; its value comes back as JSON. Chromium
/// runs with `--allow-file-access-from-files` so that the driver may reach
/// into the frame.
fn drive(exe: &Path, folder: &Path, page: &str, actions: &str) -> serde_json::Value {
    let driver = folder.join("drive-test.html");
    std::fs::write(
        &driver,
        format!(
            "<!DOCTYPE html><html><body><pre id=\"out\">not run</pre>\
             <iframe id=\"f\" src=\"{page}\" width=\"1280\" height=\"900\"></iframe><script>\
             var f = document.getElementById('f');\
             function act(d) {{ {actions} }}\
             f.addEventListener('load', function () {{\
               var out = document.getElementById('out'), d = f.contentDocument;\
               try {{\
                 if (d.body.getAttribute('data-ready') !== '1') {{ throw new Error('the page script did not run'); }}\
                 out.textContent = JSON.stringify({{ ok: act(d) }});\
               }} catch (e) {{ out.textContent = JSON.stringify({{ error: String(e) }}); }}\
             }});</script></body></html>"
        ),
    )
    .unwrap();
    let profile = tempfile::tempdir().unwrap();
    let out = Command::new(exe)
        .args(chromium_args(profile.path()))
        .arg("--allow-file-access-from-files")
        .arg("--dump-dom")
        .arg(format!("file://{}", driver.display()))
        .output()
        .expect("chromium runs");
    let dom = String::from_utf8_lossy(&out.stdout);
    let open = "<pre id=\"out\">";
    let start = dom.find(open).expect("the driver page") + open.len();
    let text = strip_tags(&dom[start..start + dom[start..].find("</pre>").unwrap()]);
    let v: serde_json::Value =
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("driver output {text:?}: {e}"));
    assert!(v.get("error").is_none(), "driving {page}: {}", v["error"]);
    v["ok"].clone()
}

fn assert_clean(r: &Rendered, what: &str) {
    assert!(
        r.dom.contains("<body data-ready=\"1\">"),
        "{what}: the page's script did not run to its end"
    );
    assert!(r.console.is_empty(), "{what}: console: {:?}", r.console);
}

fn numbers_page(dir: &Path) -> PathBuf {
    let mut d = Document::new();
    d.heading(1, "Numbers").paragraph("A table to sort.");
    let mut t = Table::new(["value", "name"]);
    for (v, n) in [
        ("10", "ten"),
        ("9.5 [9.1, 9.9]", "nine and a half"),
        ("100.0 % (5/5)", "hundred"),
        ("−1", "minus one"),
        ("–", "none"),
    ] {
        t.row([v.to_string(), md_code(n)]);
    }
    d.table(t);
    // Tables of ten rows or more have a filter box.
    let mut long = Table::new(["row"]);
    for i in 1..=12 {
        long.row([format!("row {i}")]);
    }
    d.table(long);
    let file = dir.join("index.html");
    std::fs::write(&file, page(&d, dir, &Extras::default())).unwrap();
    file
}

#[test]
fn tables_sort_as_numbers_and_filter_by_text() {
    let Some(exe) = chromium() else { return };
    let dir = tempfile::tempdir().unwrap();
    let file = numbers_page(dir.path());
    let plain = render(&exe, &file, "");
    assert_clean(&plain, "numbers page");
    assert_eq!(
        first_cells(&plain.dom, 0),
        ["10", "9.5 [9.1, 9.9]", "100.0 % (5/5)", "−1", "–"]
    );
    let up = render(&exe, &file, "sort=0:0");
    assert_clean(&up, "sorted");
    assert_eq!(
        first_cells(&up.dom, 0),
        ["−1", "9.5 [9.1, 9.9]", "10", "100.0 % (5/5)", "–"]
    );
    let down = render(&exe, &file, "sort=0:0:desc");
    assert_eq!(
        first_cells(&down.dom, 0),
        ["100.0 % (5/5)", "10", "9.5 [9.1, 9.9]", "−1", "–"]
    );
    assert!(
        !plain.dom.contains("data-table=\"0\""),
        "no filter box on 5 rows"
    );
    let filtered = render(&exe, &file, "filter=1:row%201");
    assert_clean(&filtered, "filtered");
    assert_eq!(
        first_cells(&filtered.dom, 1),
        ["row 1", "row 10", "row 11", "row 12"]
    );
    assert!(filtered.dom.contains("4 of 12 rows"));
    screenshot(&exe, &file, "numbers");
}

#[test]
fn a_hostile_name_injects_nothing() {
    let Some(exe) = chromium() else { return };
    let dir = tempfile::tempdir().unwrap();
    let hostile = "<script>document.title='pwned'</script><img src=x onerror=\"document.body.setAttribute('data-pwned','1')\">\"' é 漢";
    let mut d = Document::new();
    d.heading(1, format!("Run of {}", md_code(hostile)));
    d.paragraph(md_text(hostile));
    let mut t = Table::new([md_code(hostile)]);
    t.row([md_text(hostile)]);
    d.table(t);
    d.list([md_code(hostile)]);
    d.figure(hostile, "missing.svg");
    let file = dir.path().join("index.html");
    std::fs::write(&file, page(&d, dir.path(), &Extras::default())).unwrap();
    let r = render(&exe, &file, "");
    assert_clean(&r, "hostile page");
    assert!(
        !r.dom.contains("data-pwned=\"1\""),
        "an injected handler ran"
    );
    assert!(!r.dom.contains("<img src=\"x\""), "an injected element");
    assert_eq!(
        r.dom.matches("<script").count(),
        1,
        "only the page's script"
    );
    assert!(r.dom.contains("<title>Run of &lt;script&gt;"));
    assert!(r.dom.contains("é 漢"));
    screenshot(&exe, &file, "hostile");
}

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Runs the castaway binary from the repository root.
fn castaway(args: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_castaway"))
        .current_dir(repo())
        .args(args)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "castaway {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The text of every cell of column `col` of table `index`, in order.
fn column(dom: &str, index: usize, col: usize) -> Vec<String> {
    let start = dom.find(&format!("id=\"table-{index}\"")).unwrap();
    let body = &dom[start..];
    let body = &body[body.find("<tbody>").unwrap()..body.find("</tbody>").unwrap()];
    body.split("<tr")
        .skip(1)
        .filter_map(|r| {
            let cell = r.split("<td>").nth(col + 1)?;
            Some(strip_tags(cell.split("</td>").next()?))
        })
        .collect()
}

/// The leading number of a cell as the page reads it (`–` has none).
fn leading_number(cell: &str) -> Option<f64> {
    let t: String = cell
        .replace('−', "-")
        .chars()
        .filter(|c| !matches!(c, ',' | ' ' | '\u{2009}' | '\u{202f}'))
        .collect();
    let end = t
        .char_indices()
        .take_while(|(i, c)| c.is_ascii_digit() || *c == '.' || (*i == 0 && *c == '-'))
        .count();
    t[..end].parse().ok()
}

/// Sorting table `index` by column `col` (through the page's hash) puts the
/// numbers of that column in order, both ways.
fn assert_sorts(exe: &Path, file: &Path, index: usize, col: usize) {
    for desc in [false, true] {
        let hash = format!("sort={index}:{col}{}", if desc { ":desc" } else { "" });
        let r = render(exe, file, &hash);
        assert_clean(&r, &hash);
        let numbers: Vec<f64> = column(&r.dom, index, col)
            .iter()
            .filter_map(|c| leading_number(c))
            .collect();
        assert!(numbers.len() >= 2, "{hash}: too few numbers to sort");
        let ordered = numbers
            .windows(2)
            .all(|w| if desc { w[0] >= w[1] } else { w[0] <= w[1] });
        assert!(ordered, "{hash}: {numbers:?}");
    }
}

/// The number of rows of every table in `report.md`, in order.
fn markdown_table_rows(md: &str) -> Vec<usize> {
    let mut counts = Vec::new();
    let mut rows: Option<usize> = None;
    for line in md.lines().chain(std::iter::once("")) {
        if line.starts_with('|') {
            *rows.get_or_insert(0) += 1;
        } else if let Some(n) = rows.take() {
            counts.push(n - 2); // the header and its separator
        }
    }
    counts
}

fn assert_tables_match_report(dom: &str, folder: &Path) {
    let md = std::fs::read_to_string(folder.join("report.md")).unwrap();
    for (i, n) in markdown_table_rows(&md).into_iter().enumerate() {
        assert_eq!(column(dom, i, 0).len(), n, "table {i}: rows of report.md");
    }
}

#[test]
fn a_run_page_replays_the_mission() {
    let Some(exe) = chromium() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    castaway(&[
        "run",
        "scenarios/paper-showcase.toml",
        "--steps",
        "30",
        "--out",
        out.to_str().unwrap(),
    ]);
    let file = out.join("index.html");
    let first = render(&exe, &file, "");
    assert_clean(&first, "run page");
    assert!(
        first.dom.contains("data-replay-ready=\"1\""),
        "the replay started"
    );
    assert!(
        first.dom.contains("step 0 / 30"),
        "the replay opens at step 0"
    );
    let later = render(&exe, &file, "frame=12");
    assert_clean(&later, "run page at step 12");
    assert!(
        later.dom.contains("step 12 / 30"),
        "the replay moved to step 12"
    );
    screenshot(&exe, &file, "run");
}

#[test]
fn a_compare_page_holds_its_tables_and_sorts_them() {
    let Some(exe) = chromium() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("compare");
    castaway(&[
        "compare",
        "--scenarios",
        "scenarios/paper-showcase.toml",
        "--solvers",
        "bnb,greedy,centroid",
        "--seeds",
        "0..4",
        "--steps",
        "40",
        "--jobs",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    let file = out.join("index.html");
    let r = render(&exe, &file, "");
    assert_clean(&r, "compare page");
    assert_tables_match_report(&r.dom, &out);
    // The tracking-quality table: its second column is a figure per solver.
    let tables = markdown_table_rows(&std::fs::read_to_string(out.join("report.md")).unwrap());
    let quality = tables
        .iter()
        .position(|&n| n >= 3)
        .expect("a table of three solvers");
    assert_sorts(&exe, &file, quality, 1);
    assert_plots_interact(&exe, &out);
    assert_replays_move_together(&exe, &out);
    screenshot(&exe, &file, "compare");
}

/// The compare page's plots: a point under the pointer names its solver
/// and seed, a legend click hides its solver and a second shows it again,
/// and the log axis switches to linear.
fn assert_plots_interact(exe: &Path, out: &Path) {
    let v = drive(
        exe,
        out,
        "index.html",
        r#"
        var figs = d.querySelectorAll('figure.has-chart');
        var q = figs[0];
        function series(fig) { return fig.querySelectorAll('g.series').length; }
        function ticks(fig) { return Array.prototype.map.call(fig.querySelectorAll('text.tick-y'), function (t) { return t.textContent; }); }
        var r = { charts: figs.length, ready: Array.prototype.every.call(figs, function (f) { return f.getAttribute('data-chart-ready') === '1'; }) };
        var p = q.chartPoint(1, 0);
        var svg = q.querySelector('svg'), box = svg.getBoundingClientRect(), k = box.width / 900;
        svg.dispatchEvent(new MouseEvent('mousemove', { clientX: box.left + p[0] * k, clientY: box.top + p[1] * k, bubbles: true }));
        var tip = q.querySelector('.chart-tip');
        r.tip = tip.hidden ? '' : tip.textContent;
        r.before = series(q);
        q.querySelector('button.chart-legend[data-series="0"]').click();
        r.hidden = series(q);
        r.hiddenGone = !q.querySelector('g.series[data-series="0"]');
        q.querySelector('button.chart-legend[data-series="0"]').click();
        r.shown = series(q);
        r.logTicks = ticks(q);
        var scale = q.querySelector('button.chart-scale');
        r.scaleBefore = scale.textContent;
        scale.click();
        r.scaleAfter = scale.textContent;
        r.linearTicks = ticks(q);
        r.imgHidden = q.querySelector('img').hidden;
        return r;
        "#,
    );
    // quality, solve time, profile, covariance over time.
    assert_eq!(v["charts"], 4, "{v}");
    assert_eq!(v["ready"], true, "{v}");
    let tip = v["tip"].as_str().unwrap();
    assert!(
        tip.starts_with("greedy") && tip.contains("seed index 0"),
        "{v}"
    );
    assert_eq!(
        (
            v["before"].as_u64(),
            v["hidden"].as_u64(),
            v["shown"].as_u64()
        ),
        (Some(3), Some(2), Some(3)),
        "{v}"
    );
    assert_eq!(v["hiddenGone"], true, "{v}");
    assert_eq!(v["scaleBefore"], "y: log scale", "{v}");
    assert_eq!(v["scaleAfter"], "y: linear scale", "{v}");
    assert_ne!(v["logTicks"], v["linearTicks"], "{v}");
    assert_eq!(v["imgHidden"], true, "the chart replaced the image: {v}");
}

/// The compare page's two replays share one cursor: a step forward in the
/// first shows the same step in the second, and scrubbing the second moves
/// the first.
fn assert_replays_move_together(exe: &Path, out: &Path) {
    let v = drive(
        exe,
        out,
        "index.html",
        r#"
        var s = d.querySelectorAll('.replay-sync section.replay');
        function clock(i) { return s[i].querySelector('.replay-clock').textContent.split(' ·')[0]; }
        var r = { replays: s.length, titles: [s[0].querySelector('.replay-title').textContent, s[1].querySelector('.replay-title').textContent] };
        s[0].querySelector('[data-act=fwd]').click();
        s[0].querySelector('[data-act=fwd]').click();
        r.afterStep = [clock(0), clock(1)];
        var scrub = s[1].querySelector('.replay-scrub');
        scrub.value = '25';
        scrub.dispatchEvent(new Event('input'));
        r.afterScrub = [clock(0), clock(1)];
        return r;
        "#,
    );
    assert_eq!(v["replays"], 2, "{v}");
    assert_eq!(v["titles"][0], "solver bnb", "{v}");
    assert_eq!(v["afterStep"][0], "step 2 / 40", "{v}");
    assert_eq!(v["afterStep"][1], "step 2 / 40", "{v}");
    assert_eq!(v["afterScrub"][0], "step 25 / 40", "{v}");
    assert_eq!(v["afterScrub"][1], "step 25 / 40", "{v}");
}

#[test]
fn a_solve_page_holds_its_tables_and_sorts_them() {
    let Some(exe) = chromium() else { return };
    let dir = tempfile::tempdir().unwrap();
    let instances = dir.path().join("instances");
    std::fs::create_dir_all(&instances).unwrap();
    let mut library: Vec<PathBuf> = std::fs::read_dir(repo().join("scenarios/instances"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    library.sort();
    for p in library
        .iter()
        .filter(|p| p.to_string_lossy().contains("/k3-"))
        .step_by(17)
    {
        std::fs::copy(p, instances.join(p.file_name().unwrap())).unwrap();
    }
    let out = dir.path().join("solve");
    castaway(&[
        "solve",
        "--instances",
        instances.to_str().unwrap(),
        "--solvers",
        "exhaustive,bnb,greedy",
        "--out",
        out.to_str().unwrap(),
    ]);
    let file = out.join("index.html");
    let r = render(&exe, &file, "");
    assert_clean(&r, "solve page");
    assert_tables_match_report(&r.dom, &out);
    let tables = markdown_table_rows(&std::fs::read_to_string(out.join("report.md")).unwrap());
    let summary = tables
        .iter()
        .position(|&n| n >= 3)
        .expect("a table of three solvers");
    assert_sorts(&exe, &file, summary, 1);
    // The wall-time distribution names each point's instance; the profile
    // starts on a log τ axis.
    let v = drive(
        &exe,
        &out,
        "index.html",
        r#"
        var figs = d.querySelectorAll('figure.has-chart');
        var dist = figs[figs.length - 1];
        dist.chartPoint(1, 0);
        return { charts: figs.length, tip: dist.querySelector('.chart-tip').textContent,
                 profileScale: figs[0].querySelector('button.chart-scale').textContent };
        "#,
    );
    assert_eq!(v["charts"], 2, "{v}");
    let tip = v["tip"].as_str().unwrap();
    assert!(
        tip.starts_with("bnb") && tip.contains("instance k3-"),
        "{v}"
    );
    assert_eq!(v["profileScale"], "x: log scale", "{v}");
    screenshot(&exe, &file, "solve");
}
