//! Markdown of the reports: names as code spans that cannot break out of
//! their span or their table cell, free text escaped, and the number formats
//! every report shares.
//!
//! Solver, scenario and experiment names are labels (`Validator::label`: no
//! control characters, at most 128 characters), so they may hold a backtick
//! or a `|`. In CommonMark a code span is closed by a backtick run of the
//! length that opened it, so [`md_code`] fences the name with one backtick
//! more than its longest run (padded with a space where the name starts or
//! ends with a backtick or a space, which the span strips again). In a GFM
//! table a `|` splits the cell even inside a code span unless it is escaped
//! as `\|`, which the table then renders as `|`: names in table cells go
//! through [`md_code_cell`], free text in cells through [`md_cell`]. Free
//! text in prose (descriptions) goes through [`md_text`].

/// `name` as an inline code span for prose (headings, sentences, lists).
pub fn md_code(name: &str) -> String {
    if name.is_empty() {
        return "` `".into();
    }
    let mut longest = 0usize;
    let mut run = 0usize;
    for ch in name.chars() {
        if ch == '`' {
            run += 1;
            longest = longest.max(run);
        } else {
            run = 0;
        }
    }
    let fence = "`".repeat(longest + 1);
    let pad = |c: Option<char>| matches!(c, Some('`') | Some(' '));
    if pad(name.chars().next()) || pad(name.chars().last()) {
        format!("{fence} {name} {fence}")
    } else {
        format!("{fence}{name}{fence}")
    }
}

/// `name` as an inline code span inside a table cell: [`md_code`] with every
/// `|` escaped, so the cell does not split.
pub fn md_code_cell(name: &str) -> String {
    md_code(name).replace('|', "\\|")
}

/// Characters that markdown may read as markup, escaped by [`md_text`].
const MARKUP: &[char] = &[
    '\\', '`', '*', '_', '[', ']', '<', '>', '|', '~', '&', '#', '!',
];

/// Free text (a description) in prose or a table cell: every markup
/// character escaped with a backslash (CommonMark: any ASCII punctuation may
/// be escaped), so it renders as written.
pub fn md_text(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for ch in text.chars() {
        if MARKUP.contains(&ch) {
            out.push('\\');
        }
        out.push(ch);
    }
    out
}

/// Free text in a table cell (as [`md_text`], which escapes `|` too).
pub fn md_cell(text: &str) -> String {
    md_text(text)
}

/// `x` with 4 significant digits for tables (`–` for NaN).
pub fn sig(x: f64) -> String {
    if !x.is_finite() {
        return if x.is_nan() {
            "–".into()
        } else {
            format!("{x}")
        };
    }
    if x == 0.0 {
        return "0".into();
    }
    let mag = x.abs().log10().floor() as i32;
    if !(-3..6).contains(&mag) {
        return format!("{x:.3e}");
    }
    let decimals = (3 - mag).max(0) as usize;
    format!("{x:.decimals$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The text a CommonMark code span renders (the rules of spec §6.1:
    /// a run of n backticks opens, the next run of exactly n closes, one
    /// space is stripped from each end when both ends are spaces).
    fn render_code_span(s: &str) -> Option<String> {
        let open = s.chars().take_while(|&c| c == '`').count();
        let body: Vec<char> = s.chars().skip(open).collect();
        let mut i = 0;
        while i < body.len() {
            if body[i] == '`' {
                let run = body[i..].iter().take_while(|&&c| c == '`').count();
                if run == open {
                    if i + run != body.len() {
                        return None; // closed early: text after the span
                    }
                    let mut inner: String = body[..i].iter().collect();
                    if inner.len() >= 2
                        && inner.starts_with(' ')
                        && inner.ends_with(' ')
                        && !inner.chars().all(|c| c == ' ')
                    {
                        inner = inner[1..inner.len() - 1].to_string();
                    }
                    return Some(inner);
                }
                i += run;
            } else {
                i += 1;
            }
        }
        None
    }

    #[test]
    fn a_code_span_holds_any_name() {
        for name in [
            "bnb", "a`b", "``x", "x``", "`", "a ``` b", " lead", "trail ", "a|b",
        ] {
            let span = md_code(name);
            assert_eq!(
                render_code_span(&span).as_deref(),
                Some(name),
                "{name:?} as {span:?}"
            );
        }
        assert_eq!(md_code("bnb"), "`bnb`");
    }

    #[test]
    fn a_cell_never_holds_an_unescaped_pipe() {
        for s in [md_code_cell("a|b|c"), md_cell("x | y")] {
            let bare = s.replace("\\|", "");
            assert!(!bare.contains('|'), "{s}");
        }
        assert_eq!(md_code_cell("a|b"), "`a\\|b`");
    }

    #[test]
    fn free_text_is_escaped() {
        assert_eq!(
            md_text("*a* _b_ [c](d) `e`"),
            "\\*a\\* \\_b\\_ \\[c\\](d) \\`e\\`"
        );
        assert_eq!(md_text("plain words, 3.5 m"), "plain words, 3.5 m");
    }
}
