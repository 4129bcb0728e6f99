//! `index.html`: a report [`Document`] as one self-contained page (issue 23).
//!
//! Inline CSS and script, no network: the page opens from disk. Every table
//! can be sorted (click a header; numbers sort as numbers) and filtered (the
//! box above it keeps the rows holding the text); the location hash
//! `#sort=T:C` or `#sort=T:C:desc` (table `T`, column `C`, from 0) sorts a
//! table when the page opens and `#filter=T:text` filters one (joined by
//! `&`; tables of at least ten rows have the filter box), so a view can be
//! shared as a link. The
//! folder's SVG plots are embedded as images (`<img>` never runs a script,
//! whatever text a plot holds), and the data files of the folder are linked.
//! All text comes through [`inline_html`] or [`escape_html`]; the only markup
//! is the page's own. `<body data-ready="1">` marks a page whose script has
//! run (the browser tests wait for it).

use std::fmt::Write as _;
use std::path::Path;

use super::chart::Chart;
use super::document::{escape_html, inline_html, Block, Document, Table};

/// Extra parts of a page that the report's own code makes (a mission
/// replay): trusted markup, placed after the report's blocks.
#[derive(Debug, Clone, Default)]
pub struct Extras {
    pub sections: Vec<String>,
}

/// The page of `doc` for the output folder `folder` (its plots embedded, its
/// data files linked).
pub fn page(doc: &Document, folder: &Path, extras: &Extras) -> String {
    let mut body = String::new();
    let mut tables = 0usize;
    for b in &doc.blocks {
        block_html(b, folder, &mut tables, &mut body);
    }
    for s in &extras.sections {
        body.push_str(s);
    }
    body.push_str(&files_html(folder, has_files_section(doc)));
    let (chart_style, chart_script) = if has_charts(doc) {
        (CHART_STYLE, CHART_SCRIPT)
    } else {
        ("", "")
    };
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>{}</title>\n<style>{STYLE}{chart_style}</style>\n</head>\n<body>\n<main>\n{body}</main>\n\
         <script>{chart_script}{SCRIPT}</script>\n</body>\n</html>\n",
        escape_html(&doc.title())
    )
}

fn has_charts(doc: &Document) -> bool {
    doc.blocks
        .iter()
        .any(|b| matches!(b, Block::Figure { chart: Some(_), .. }))
}

/// The interactive plots' script ([`super::chart`]).
const CHART_SCRIPT: &str = include_str!("chart.js");

const CHART_STYLE: &str = "
.chart{position:relative;max-width:900px}.chart-svg{width:100%;height:auto;display:block;border:1px solid #eaeef2}
.chart-bar{display:flex;flex-wrap:wrap;gap:.3rem;margin:.3rem 0}
.chart-bar button{font:inherit;font-size:.82rem;padding:.1rem .45rem;border:1px solid #d0d7de;border-radius:4px;background:#fff;cursor:pointer}
.chart-legend.off{opacity:.45;text-decoration:line-through}.chart-scale{margin-left:auto}
.chart-swatch{display:inline-block;width:.8em;height:.8em;margin-right:.35em;border-radius:2px;vertical-align:-.05em}
.chart-tip{position:absolute;pointer-events:none;background:rgba(255,255,255,.96);border:1px solid #8c959f;border-radius:4px;padding:.25rem .45rem;font-size:.8rem;white-space:nowrap;box-shadow:0 1px 4px rgba(0,0,0,.15)}
.chart-tip-head{font-weight:600}.chart-note{color:#57606a;font-size:.85rem}
";

/// Writes `index.html` beside the report in `folder`.
///
/// # Errors
/// The write's [`crate::files::OutputError`].
pub fn write_index(
    doc: &Document,
    folder: &Path,
    extras: &Extras,
) -> Result<(), crate::files::OutputError> {
    crate::files::write_atomic(
        &folder.join("index.html"),
        page(doc, folder, extras).as_bytes(),
    )
}

fn block_html(b: &Block, folder: &Path, tables: &mut usize, html: &mut String) {
    match b {
        Block::Heading { level, text } => {
            let _ = writeln!(html, "<h{level}>{}</h{level}>", inline_html(text));
        }
        Block::Paragraph(text) => {
            let _ = writeln!(html, "<p>{}</p>", inline_html(&text.replace('\n', " ")));
        }
        Block::List(items) => {
            html.push_str("<ul>\n");
            for i in items {
                let _ = writeln!(html, "<li>{}</li>", inline_html(i));
            }
            html.push_str("</ul>\n");
        }
        Block::Table(t) => {
            table_html(t, *tables, html);
            *tables += 1;
        }
        Block::Figure { alt, file, chart } => {
            figure_html(alt, file, chart.as_deref(), folder, html);
        }
        Block::PageOnly(markup) => html.push_str(markup),
        Block::Code { text, .. } => {
            let _ = writeln!(html, "<pre><code>{}</code></pre>", escape_html(text));
        }
    }
}

/// Tables with fewer rows than this get no filter box.
const FILTER_MIN_ROWS: usize = 10;

fn table_html(t: &Table, index: usize, html: &mut String) {
    if t.rows.len() >= FILTER_MIN_ROWS {
        table_tools(index, html);
    }
    table_body(t, index, html);
}

fn table_tools(index: usize, html: &mut String) {
    let _ = writeln!(
        html,
        "<div class=\"tools\"><input type=\"search\" class=\"filter\" data-table=\"{index}\" \
         placeholder=\"filter rows\" aria-label=\"filter the rows of table {index}\"> \
         <span class=\"shown\"></span></div>"
    );
}

fn table_body(t: &Table, index: usize, html: &mut String) {
    let _ = writeln!(
        html,
        "<div class=\"scroll\"><table class=\"data\" id=\"table-{index}\">"
    );
    html.push_str("<thead><tr>");
    for (c, h) in t.header.iter().enumerate() {
        let _ = write!(
            html,
            "<th data-col=\"{c}\" title=\"sort\">{}</th>",
            inline_html(h)
        );
    }
    html.push_str("</tr></thead>\n<tbody>\n");
    for r in &t.rows {
        html.push_str("<tr>");
        for c in r {
            let _ = write!(html, "<td>{}</td>", inline_html(c));
        }
        html.push_str("</tr>\n");
    }
    html.push_str("</tbody></table></div>\n");
}

/// A plot of the folder as an embedded image (a link when it is not there),
/// drawn interactively from `chart` when the report gives its data (the
/// image then stays as the fallback of a page whose script does not run).
fn figure_html(alt: &str, file: &str, chart: Option<&Chart>, folder: &Path, html: &mut String) {
    let safe_name = !file.contains('/') && !file.contains('\\') && !file.starts_with('.');
    let svg = safe_name
        .then(|| std::fs::read(folder.join(file)).ok())
        .flatten()
        .filter(|_| file.ends_with(".svg"));
    let alt_html = escape_html(alt);
    let file_html = escape_html(file);
    if svg.is_none() && chart.is_none() {
        let _ = writeln!(
            html,
            "<p class=\"missing\">{alt_html}: <a href=\"{file_html}\">{file_html}</a></p>"
        );
        return;
    }
    html.push_str(if chart.is_some() {
        "<figure class=\"has-chart\">"
    } else {
        "<figure>"
    });
    if let Some(bytes) = svg {
        let _ = write!(
            html,
            "<img alt=\"{alt_html}\" src=\"data:image/svg+xml;base64,{}\">",
            base64(&bytes)
        );
    }
    if let Some(c) = chart {
        let _ = write!(
            html,
            "<script type=\"application/json\" class=\"chart-data\">{}</script>",
            c.json()
        );
    }
    let hint = if chart.is_some() {
        " \u{2014} point at a mark for its values, click a legend entry to hide or show it"
    } else {
        ""
    };
    let _ = writeln!(
        html,
        "<figcaption>{alt_html} (<a href=\"{file_html}\">{file_html}</a>){hint}</figcaption></figure>"
    );
}

/// Whether the report has its own "Files" section (the links then go under
/// it, without a second heading).
fn has_files_section(doc: &Document) -> bool {
    doc.blocks
        .iter()
        .any(|b| matches!(b, Block::Heading { text, .. } if text.trim() == "Files"))
}

/// Links to the folder's data files (CSV, JSON, markdown), under a "Files"
/// heading unless the report has one.
fn files_html(folder: &Path, report_has_heading: bool) -> String {
    let mut names: Vec<String> = std::fs::read_dir(folder)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| [".csv", ".json", ".md"].iter().any(|x| n.ends_with(x)))
        .collect();
    names.sort();
    if names.is_empty() {
        return String::new();
    }
    let mut html = if report_has_heading {
        String::from("<p>Open:</p>\n<ul class=\"files\">\n")
    } else {
        String::from("<h2>Files</h2>\n<ul class=\"files\">\n")
    };
    for n in names {
        let _ = writeln!(
            html,
            "<li><a href=\"{}\">{}</a></li>",
            escape_html(&n),
            escape_html(&n)
        );
    }
    html.push_str("</ul>\n");
    html
}

/// Standard base64 (RFC 4648, with padding).
fn base64(bytes: &[u8]) -> String {
    const ABC: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let sextet = |n: u32, shift: u32| ABC[((n >> shift) & 63) as usize];
    let mut out = Vec::with_capacity(bytes.len().div_ceil(3) * 4);
    let chunks = bytes.chunks_exact(3);
    let rest = chunks.remainder();
    for c in chunks {
        let n = (u32::from(c[0]) << 16) | (u32::from(c[1]) << 8) | u32::from(c[2]);
        out.extend_from_slice(&[sextet(n, 18), sextet(n, 12), sextet(n, 6), sextet(n, 0)]);
    }
    if !rest.is_empty() {
        let second = rest.get(1).copied().unwrap_or(0);
        let n = (u32::from(rest[0]) << 16) | (u32::from(second) << 8);
        let third = if rest.len() == 2 { sextet(n, 6) } else { b'=' };
        out.extend_from_slice(&[sextet(n, 18), sextet(n, 12), third, b'=']);
    }
    // Every byte is one of the alphabet's or '=': ASCII.
    String::from_utf8(out).unwrap_or_default()
}

const STYLE: &str = "
body{font:15px/1.45 system-ui,sans-serif;margin:0;color:#1b1f24;background:#fff}
main{max-width:1200px;margin:0 auto;padding:1rem 1.5rem 3rem}
h1{font-size:1.6rem}h2{font-size:1.25rem;margin-top:2rem;border-bottom:1px solid #d0d7de}
code{font:0.9em ui-monospace,monospace;background:#f3f4f6;padding:0 .2em;border-radius:3px}
pre{background:#f6f8fa;padding:.6rem;overflow:auto}
.scroll{overflow:auto;max-height:70vh;margin-bottom:1rem}
table.data{border-collapse:collapse;font-size:.9rem}
table.data th,table.data td{border:1px solid #d0d7de;padding:.2rem .5rem;text-align:left;vertical-align:top}
table.data th{background:#f6f8fa;cursor:pointer;position:sticky;top:0;user-select:none}
table.data th[data-dir=asc]::after{content:' \\25B2'}table.data th[data-dir=desc]::after{content:' \\25BC'}
table.data tbody tr:nth-child(even){background:#fafbfc}
table.data td:not(:first-child){white-space:nowrap}
.tools{margin:.6rem 0 .3rem}.tools input{padding:.15rem .4rem;width:16rem}.shown{color:#57606a;font-size:.85rem}
figure{margin:1rem 0}figure img{max-width:100%;height:auto;border:1px solid #eaeef2}
figcaption{color:#57606a;font-size:.85rem}
";

const SCRIPT: &str = r#"
(function () {
  'use strict';
  function cellValue(td) {
    var t = td.textContent.trim();
    var m = t.replace(/[,\u2009\u202f ]/g, '').match(/^[-\u2212+]?(\d+\.?\d*|\.\d+)(e[-+]?\d+)?/i);
    if (m) { return { num: parseFloat(m[0].replace('\u2212', '-')), text: t }; }
    return { num: null, text: t };
  }
  function sortTable(table, col, dir) {
    var body = table.tBodies[0];
    var rows = Array.prototype.slice.call(body.rows);
    var keyed = rows.map(function (r, i) { return { r: r, i: i, v: cellValue(r.cells[col] || r.cells[0]) }; });
    // Numbers sort as numbers, text as text; cells without a number (–,
    // blank) stay after the numbers in both directions; ties keep the order.
    keyed.sort(function (a, b) {
      var x = a.v, y = b.v, c;
      if ((x.num === null) !== (y.num === null)) { return x.num === null ? 1 : -1; }
      c = x.num !== null ? x.num - y.num : x.text.localeCompare(y.text);
      if (c === 0) { return a.i - b.i; }
      return dir === 'desc' ? -c : c;
    });
    keyed.forEach(function (k) { body.appendChild(k.r); });
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th, i) {
      if (i === col) { th.setAttribute('data-dir', dir); } else { th.removeAttribute('data-dir'); }
    });
  }
  function filterTable(table, text, shown) {
    var q = text.toLowerCase(), n = 0, rows = table.tBodies[0].rows;
    for (var i = 0; i < rows.length; i++) {
      var hit = !q || rows[i].textContent.toLowerCase().indexOf(q) >= 0;
      rows[i].style.display = hit ? '' : 'none';
      if (hit) { n++; }
    }
    if (shown) { shown.textContent = q ? n + ' of ' + rows.length + ' rows' : ''; }
  }
  var tables = document.querySelectorAll('table.data');
  Array.prototype.forEach.call(tables, function (table) {
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th, col) {
      th.addEventListener('click', function () {
        sortTable(table, col, th.getAttribute('data-dir') === 'asc' ? 'desc' : 'asc');
      });
    });
  });
  Array.prototype.forEach.call(document.querySelectorAll('input.filter'), function (input) {
    var table = document.getElementById('table-' + input.getAttribute('data-table'));
    var shown = input.parentNode.querySelector('.shown');
    input.addEventListener('input', function () { filterTable(table, input.value, shown); });
  });
  var m = /sort=(\d+):(\d+)(:desc)?/.exec(location.hash);
  if (m) {
    var t = document.getElementById('table-' + m[1]);
    if (t) { sortTable(t, parseInt(m[2], 10), m[3] ? 'desc' : 'asc'); }
  }
  var f = /filter=(\d+):([^&]*)/.exec(location.hash);
  if (f) {
    var input = document.querySelector('input.filter[data-table="' + f[1] + '"]');
    if (input) {
      input.value = decodeURIComponent(f[2]);
      input.dispatchEvent(new Event('input'));
    }
  }
  document.body.setAttribute('data-ready', '1');
})();
"#;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::markdown::{md_code, md_text};

    #[test]
    fn base64_matches_rfc_4648() {
        for (raw, enc) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(raw.as_bytes()), enc);
        }
    }

    #[test]
    fn a_hostile_report_is_text_on_the_page() {
        let dir = tempfile::tempdir().unwrap();
        let hostile = "<script>alert(1)</script>\" onload='x' é";
        let mut d = Document::new();
        d.heading(1, format!("Run of {}", md_code(hostile)));
        d.paragraph(md_text(hostile));
        let mut t = Table::new([md_code(hostile)]);
        t.row([md_text(hostile)]);
        d.table(t);
        d.figure(hostile, "../../etc/passwd");
        let html = page(&d, dir.path(), &Extras::default());
        assert_eq!(
            html.matches("<script>").count(),
            1,
            "only the page's own script"
        );
        assert!(!html.contains("onload='x'"));
        assert!(html.contains("&lt;script&gt;alert(1)&lt;/script&gt;"));
        assert!(html.contains("<title>Run of &lt;script&gt;"));
    }

    #[test]
    fn plots_are_embedded_and_files_linked() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("p.svg"), "<svg/>").unwrap();
        std::fs::write(dir.path().join("runs.csv"), "a\n").unwrap();
        let mut d = Document::new();
        d.heading(1, "x").figure("the plot", "p.svg");
        let html = page(&d, dir.path(), &Extras::default());
        assert!(html.contains(&format!("data:image/svg+xml;base64,{}", base64(b"<svg/>"))));
        assert!(html.contains("<a href=\"runs.csv\">runs.csv</a>"));
    }
}
