//! Report sections that several commands share, as [`Document`] blocks
//! (issue 23): the "Environment" section of a folder's rows, and the cell
//! text helper of tables built from rows.

use std::collections::BTreeMap;

use super::document::{Document, Table};
use crate::environment::{Environment, Environments, ENVIRONMENTS_FILE, ENV_COLUMN};

/// Free text in a table cell: [`super::markdown::md_text`] without the
/// escape of `|`, which the markdown renderer of a [`Table`] adds itself (so
/// the cell reads `a\|b` in `report.md`, as [`super::markdown::md_cell`]
/// wrote it, and `a|b` on the page).
pub fn cell_text(text: &str) -> String {
    text.split('|')
        .map(super::markdown::md_text)
        .collect::<Vec<_>>()
        .join("|")
}

/// The "Environment" section's body: a paragraph naming how many `unit`
/// (rows, missions) came from how many environments, then one column per
/// environment the rows came from (`counts`: rows by `env` id; an empty id is
/// a row written before environments were recorded) with its row count, the
/// dates it was used and the fields of [`Environment::fields`].
pub fn environment(
    doc: &mut Document,
    envs: &Environments,
    counts: &BTreeMap<String, usize>,
    unit: &str,
) {
    let total: usize = counts.values().sum();
    doc.paragraph(format!(
        "The {total} {unit} of this folder were made in {} environment(s): the `{ENV_COLUMN}` column of each row names its environment, described in `{ENVIRONMENTS_FILE}`.",
        counts.len()
    ));
    let ids: Vec<&String> = counts.keys().collect();
    let header = std::iter::once(String::new()).chain(ids.iter().map(|id| {
        if id.is_empty() {
            "not recorded".to_string()
        } else {
            format!("`{id}`")
        }
    }));
    let mut table = Table::new(header);
    let mut line = |label: &str, value: &dyn Fn(&str) -> String| {
        let cells = std::iter::once(label.to_string()).chain(ids.iter().map(|id| value(id)));
        table.row(cells);
    };
    line(unit, &|id| counts[id].to_string());
    let rec = |id: &str| envs.0.get(id);
    line("first and last use (UTC)", &|id| match rec(id) {
        Some(r) if r.first_used == r.last_used => r.first_used.clone(),
        Some(r) => format!("{} … {}", r.first_used, r.last_used),
        None => "not recorded".into(),
    });
    for (i, label) in Environment::collect_labels().iter().enumerate() {
        line(label, &|id| match rec(id) {
            Some(r) => r.env.fields()[i].1.clone(),
            None => "not recorded".into(),
        });
    }
    doc.table(table);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::environment::{count, Current, Record};

    fn envs() -> (Environments, BTreeMap<String, usize>) {
        let mut env = Current::collect().env;
        env.cpu = "CPU | with a pipe".into();
        let mut envs = Environments::default();
        envs.0.insert(
            env.id(),
            Record {
                first_used: "2026-01-01T00:00:00Z".into(),
                last_used: "2026-01-02T00:00:00Z".into(),
                env: env.clone(),
            },
        );
        let id = env.id();
        (envs, count([id.as_str(), id.as_str(), ""]))
    }

    /// The section is `Environments::markdown`, but for the empty corner
    /// cell, which a table of the document writes as `|  |` (every cell as
    /// ` {cell} |`).
    #[test]
    fn the_section_is_the_environment_markdown() {
        let (envs, counts) = envs();
        let mut doc = Document::new();
        environment(&mut doc, &envs, &counts, "rows");
        let old = envs
            .markdown(&counts, "rows")
            .replacen("\n| |", "\n|  |", 1);
        assert_eq!(doc.markdown(), old);
        assert!(old.contains("CPU \\| with a pipe"), "{old}");
    }

    #[test]
    fn cell_text_leaves_pipes_to_the_table() {
        assert_eq!(cell_text("a|b *c*"), "a|b \\*c\\*");
        let mut t = Table::new(["x"]);
        t.row([cell_text("a|b")]);
        let mut d = Document::new();
        d.table(t);
        assert_eq!(
            d.markdown(),
            format!(
                "| x |\n|---|\n| {} |\n",
                super::super::markdown::md_cell("a|b")
            )
        );
    }
}
