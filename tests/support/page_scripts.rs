//! The script elements of a report page, for the tests that check that a
//! page holds no markup from its data (included with `#[path]`).

/// Counts of the script elements of a page.
pub struct Scripts {
    pub code: usize,
    pub data: usize,
}

/// The page with every script element cut out, and their counts. A code
/// element must hold one of the page's own scripts (from the crate's
/// sources); a data element (`type="application/json"`) must hold no `<`.
pub fn without_scripts(html: &str) -> (String, Scripts) {
    let own = [
        include_str!("../../src/report/chart.js"),
        include_str!("../../src/report/replay.js"),
    ];
    let mut rest = String::new();
    let mut counts = Scripts { code: 0, data: 0 };
    let mut s = html;
    while let Some(i) = s.find("<script") {
        rest.push_str(&s[..i]);
        let open_end = i + s[i..].find('>').expect("a closed <script> tag") + 1;
        let close = open_end + s[open_end..].find("</script>").expect("a </script>");
        let (tag, body) = (&s[i..open_end], &s[open_end..close]);
        if tag == "<script type=\"application/json\" class=\"chart-data\">"
            || tag.starts_with("<script type=\"application/json\" id=\"replay")
        {
            assert!(!body.contains('<'), "data with markup: {tag}");
            counts.data += 1;
        } else {
            assert_eq!(tag, "<script>", "an unknown script element");
            let ours = body.contains("document.body.setAttribute('data-ready', '1')")
                || own
                    .iter()
                    .any(|o| body.starts_with(o.trim_end()) || body.contains(o.trim_end()));
            assert!(ours, "a script that is not the page's own");
            counts.code += 1;
        }
        s = &s[close + "</script>".len()..];
    }
    rest.push_str(s);
    (rest, counts)
}
