//! A report as a value (issue 23): the blocks a command builds once from its
//! rows (headings, paragraphs, lists, tables, figures, code), rendered twice,
//! to `report.md` for terminals and diffs ([`Document::markdown`]) and to a
//! self-contained `index.html` for browsers ([`Document::html`],
//! [`super::html`]), so the two can never disagree and a new section is
//! written once.
//!
//! Text in blocks is inline markdown as the reports have always written it:
//! names as code spans ([`super::markdown::md_code`]), free text escaped
//! ([`super::markdown::md_text`]), `**bold**`. Table cells are inline
//! markdown *without* the `\|` of a GFM cell: the markdown renderer escapes
//! every `|` of a cell itself, so a caller never needs
//! [`super::markdown::md_code_cell`]. The HTML renderer reads that inline
//! subset ([`inline_html`]) and escapes everything else, so no string from a
//! scenario, a solver file or a CSV reaches the page as markup.

use std::fmt::Write as _;

use super::chart::Chart;

/// One block of a report.
#[derive(Debug, Clone, PartialEq)]
pub enum Block {
    /// `#`…`####` heading (`level` 1–4).
    Heading {
        level: u8,
        text: String,
    },
    /// A paragraph of inline markdown (may hold single newlines).
    Paragraph(String),
    /// A bullet list, one inline-markdown item each.
    List(Vec<String>),
    Table(Table),
    /// An image file of the report's folder (an SVG plot), and the same
    /// data as an interactive chart for the page.
    Figure {
        alt: String,
        file: String,
        chart: Option<Box<Chart>>,
    },
    /// Markup of the page only (a mission replay), made by the report's own
    /// code from escaped data; `report.md` skips it.
    PageOnly(String),
    /// A fenced code block (`lang` as the fence's info string).
    Code {
        lang: String,
        text: String,
    },
}

/// A table: a header and rows of inline-markdown cells.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Table {
    pub fn new<S: Into<String>>(header: impl IntoIterator<Item = S>) -> Table {
        Table {
            header: header.into_iter().map(Into::into).collect(),
            rows: Vec::new(),
        }
    }
    /// Appends a row (as many cells as the header; the renderers pad or cut
    /// nothing, so a short row is a bug a test catches).
    pub fn row<S: Into<String>>(&mut self, cells: impl IntoIterator<Item = S>) -> &mut Table {
        self.rows.push(cells.into_iter().map(Into::into).collect());
        self
    }
}

/// A whole report: a title (the first heading) and its blocks.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Document {
    pub blocks: Vec<Block>,
}

impl Document {
    pub fn new() -> Document {
        Document::default()
    }
    pub fn heading(&mut self, level: u8, text: impl Into<String>) -> &mut Document {
        self.blocks.push(Block::Heading {
            level: level.clamp(1, 4),
            text: text.into(),
        });
        self
    }
    pub fn paragraph(&mut self, text: impl Into<String>) -> &mut Document {
        self.blocks.push(Block::Paragraph(text.into()));
        self
    }
    pub fn list<S: Into<String>>(&mut self, items: impl IntoIterator<Item = S>) -> &mut Document {
        self.blocks
            .push(Block::List(items.into_iter().map(Into::into).collect()));
        self
    }
    pub fn table(&mut self, table: Table) -> &mut Document {
        self.blocks.push(Block::Table(table));
        self
    }
    pub fn figure(&mut self, alt: impl Into<String>, file: impl Into<String>) -> &mut Document {
        self.blocks.push(Block::Figure {
            alt: alt.into(),
            file: file.into(),
            chart: None,
        });
        self
    }
    /// A figure whose page shows `chart` (the SVG's data) interactively.
    pub fn chart(
        &mut self,
        alt: impl Into<String>,
        file: impl Into<String>,
        chart: Chart,
    ) -> &mut Document {
        self.blocks.push(Block::Figure {
            alt: alt.into(),
            file: file.into(),
            chart: Some(Box::new(chart)),
        });
        self
    }
    /// Markup for the page only (trusted: the caller's own, from escaped data).
    pub fn page_only(&mut self, html: impl Into<String>) -> &mut Document {
        self.blocks.push(Block::PageOnly(html.into()));
        self
    }
    pub fn code(&mut self, lang: impl Into<String>, text: impl Into<String>) -> &mut Document {
        self.blocks.push(Block::Code {
            lang: lang.into(),
            text: text.into(),
        });
        self
    }
    /// Appends another document's blocks.
    pub fn extend(&mut self, other: Document) -> &mut Document {
        self.blocks.extend(other.blocks);
        self
    }

    /// The text of the first heading (the page title), as plain text.
    pub fn title(&self) -> String {
        self.blocks
            .iter()
            .find_map(|b| match b {
                Block::Heading { text, .. } => Some(inline_text(text)),
                _ => None,
            })
            .unwrap_or_default()
    }

    /// The report as markdown: each block followed by one blank line, the
    /// file ending in a single newline.
    pub fn markdown(&self) -> String {
        let mut md = String::new();
        for b in &self.blocks {
            match b {
                Block::Heading { level, text } => {
                    let _ = write!(md, "{} {text}\n\n", "#".repeat(*level as usize));
                }
                Block::Paragraph(text) => {
                    let _ = write!(md, "{text}\n\n");
                }
                Block::List(items) => {
                    for item in items {
                        let _ = writeln!(md, "- {item}");
                    }
                    md.push('\n');
                }
                Block::Table(t) => {
                    md_row(&mut md, &t.header);
                    let _ = writeln!(md, "|{}", "---|".repeat(t.header.len()));
                    for r in &t.rows {
                        md_row(&mut md, r);
                    }
                    md.push('\n');
                }
                Block::Figure { alt, file, .. } => {
                    let _ = write!(md, "![{}]({})\n\n", alt_text(alt), file);
                }
                Block::PageOnly(_) => {}
                Block::Code { lang, text } => {
                    let _ = write!(md, "```{lang}\n{}\n```\n\n", text.trim_end_matches('\n'));
                }
            }
        }
        while md.ends_with("\n\n") {
            md.pop();
        }
        md
    }
}

fn md_row(md: &mut String, cells: &[String]) {
    md.push('|');
    for c in cells {
        let _ = write!(md, " {} |", cell_markdown(c));
    }
    md.push('\n');
}

/// A cell's inline markdown for a GFM table row: every `|` not already
/// escaped gets its backslash (text from [`super::markdown::md_text`] has
/// them already), newlines become spaces.
fn cell_markdown(cell: &str) -> String {
    let mut out = String::with_capacity(cell.len() + 4);
    let mut backslashes = 0usize;
    for ch in cell.chars() {
        match ch {
            '|' if backslashes.is_multiple_of(2) => out.push_str("\\|"),
            '\n' => out.push(' '),
            c => out.push(c),
        }
        backslashes = if ch == '\\' { backslashes + 1 } else { 0 };
    }
    out
}

/// Alt text of an image: brackets and backslashes escaped.
fn alt_text(alt: &str) -> String {
    alt.replace('\\', "\\\\")
        .replace('[', "\\[")
        .replace(']', "\\]")
}

/// `text` with `&`, `<`, `>`, `"` and `'` replaced by entities.
pub fn escape_html(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 8);
    for ch in text.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// One piece of inline markdown.
enum Inline<'a> {
    Text(String),
    Code(&'a str),
    Bold(Vec<Inline<'a>>),
}

/// Parses the inline subset the reports write: backslash escapes of ASCII
/// punctuation, code spans closed by a backtick run of their opening length
/// (one padding space stripped from each end when both are spaces, as
/// CommonMark does), and `**bold**`. Anything else is text.
fn parse_inline(s: &str) -> Vec<Inline<'_>> {
    let bytes = s.as_bytes();
    let mut out = Vec::new();
    let mut text = String::new();
    let mut i = 0;
    while i < bytes.len() {
        let c = bytes[i];
        if c == b'\\' && i + 1 < bytes.len() && bytes[i + 1].is_ascii_punctuation() {
            text.push(bytes[i + 1] as char);
            i += 2;
        } else if c == b'`' {
            let run = bytes[i..].iter().take_while(|&&b| b == b'`').count();
            match find_closing_run(&bytes[i + run..], run) {
                Some(end) => {
                    flush(&mut out, &mut text);
                    let inner = &s[i + run..i + run + end];
                    let inner = match inner.strip_prefix(' ').and_then(|x| x.strip_suffix(' ')) {
                        Some(x) if !x.trim().is_empty() || !inner.trim().is_empty() => x,
                        _ => inner,
                    };
                    out.push(Inline::Code(inner));
                    i += run + end + run;
                }
                None => {
                    text.push_str(&s[i..i + run]);
                    i += run;
                }
            }
        } else if s[i..].starts_with("**") {
            match s[i + 2..].find("**") {
                Some(end) if end > 0 => {
                    flush(&mut out, &mut text);
                    out.push(Inline::Bold(parse_inline(&s[i + 2..i + 2 + end])));
                    i += 2 + end + 2;
                }
                _ => {
                    text.push_str("**");
                    i += 2;
                }
            }
        } else {
            let ch = s[i..].chars().next().unwrap_or(' ');
            text.push(ch);
            i += ch.len_utf8();
        }
    }
    flush(&mut out, &mut text);
    out
}

fn flush<'a>(out: &mut Vec<Inline<'a>>, text: &mut String) {
    if !text.is_empty() {
        out.push(Inline::Text(std::mem::take(text)));
    }
}

/// Offset of the first backtick run of exactly `run` in `rest`.
fn find_closing_run(rest: &[u8], run: usize) -> Option<usize> {
    let mut j = 0;
    while j < rest.len() {
        if rest[j] == b'`' {
            let n = rest[j..].iter().take_while(|&&b| b == b'`').count();
            if n == run {
                return Some(j);
            }
            j += n;
        } else {
            j += 1;
        }
    }
    None
}

fn render_inline(pieces: &[Inline<'_>], html: &mut String) {
    for p in pieces {
        match p {
            Inline::Text(t) => html.push_str(&escape_html(t)),
            Inline::Code(c) => {
                let _ = write!(html, "<code>{}</code>", escape_html(c));
            }
            Inline::Bold(inner) => {
                html.push_str("<strong>");
                render_inline(inner, html);
                html.push_str("</strong>");
            }
        }
    }
}

/// Inline markdown as HTML (every character of the data escaped).
pub fn inline_html(s: &str) -> String {
    let mut html = String::new();
    render_inline(&parse_inline(s), &mut html);
    html
}

/// Inline markdown as plain text (code spans' content, escapes resolved).
pub fn inline_text(s: &str) -> String {
    fn walk(pieces: &[Inline<'_>], out: &mut String) {
        for p in pieces {
            match p {
                Inline::Text(t) => out.push_str(t),
                Inline::Code(c) => out.push_str(c),
                Inline::Bold(inner) => walk(inner, out),
            }
        }
    }
    let mut out = String::new();
    walk(&parse_inline(s), &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::markdown::{md_code, md_text};

    fn sample() -> Document {
        let mut d = Document::new();
        d.heading(1, "Solver comparison");
        d.paragraph(format!("Made by {}.", md_code("castaway compare a|b")));
        let mut t = Table::new(["solver", "median"]);
        t.row([md_code("x|y"), "1.5".into()]);
        d.table(t);
        d.list(["one", "two"]);
        d.figure("a plot [1]", "plot.svg");
        d.code("sh", "castaway run x\n");
        d
    }

    #[test]
    fn markdown_separates_blocks_and_escapes_cell_pipes() {
        assert_eq!(
            sample().markdown(),
            "# Solver comparison\n\nMade by `castaway compare a|b`.\n\n| solver | median |\n|---|---|\n| `x\\|y` | 1.5 |\n\n- one\n- two\n\n![a plot \\[1\\]](plot.svg)\n\n```sh\ncastaway run x\n```\n"
        );
    }

    #[test]
    fn inline_code_spans_bold_and_escapes_become_html() {
        assert_eq!(
            inline_html("**lowest** `a<b` and \\*x\\* & J*"),
            "<strong>lowest</strong> <code>a&lt;b</code> and *x* &amp; J*"
        );
        // A name holding backticks keeps its longer fence.
        assert_eq!(inline_html(&md_code("a`b")), "<code>a`b</code>");
        assert_eq!(inline_html(&md_code("`x")), "<code>`x</code>");
        assert_eq!(inline_text(&md_code("bnb")), "bnb");
    }

    #[test]
    fn hostile_names_and_descriptions_render_as_text() {
        let hostile = "<script>alert(1)</script>\"' &amp;\nnon-ASCII: é 漢";
        for s in [md_code(hostile), md_text(hostile), format!("**{hostile}**")] {
            let html = inline_html(&s);
            assert!(!html.contains("<script"), "{html}");
            assert!(!html.contains('"') && !html.contains('\''), "{html}");
            assert!(html.contains("&lt;script&gt;"), "{html}");
        }
    }

    #[test]
    fn a_cell_pipe_is_escaped_once() {
        assert_eq!(cell_markdown("a|b"), "a\\|b");
        assert_eq!(cell_markdown(&md_text("a|b")), "a\\|b");
        assert_eq!(cell_markdown(&md_text("a\\|b")), "a\\\\\\|b");
        assert_eq!(inline_text(&cell_markdown(&md_text("x|y"))), "x|y");
    }

    #[test]
    fn an_unclosed_code_span_is_text() {
        assert_eq!(inline_html("a ``b` c"), "a ``b` c");
    }
}
