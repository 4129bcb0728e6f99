//! The CI regression gate can fail (`benches/gate`, docs/benchmarks.md).
//!
//! The comparison rules of `benches/support/compare.rs` on small tables (exact
//! work counts, instruction counts within a tolerance, missing and new rows);
//! the committed baselines cover every benchmark of the subset; and a
//! deliberately slower backend (bnb solving twice, as under
//! `CASTAWAY_GATE_SLOWDOWN=bnb`) makes the work-count gate fail, naming bnb,
//! while the unchanged backends pass. The end-to-end run with callgrind is
//! `benches/gate --self-test` (valgrind is too slow for `cargo test`).

#[path = "../benches/support/cases.rs"]
mod cases;
#[path = "../benches/support/compare.rs"]
mod compare;

use compare::{compare, parse_table, Policy, Table};

fn workcounts(text: &str) -> Table {
    parse_table(text, 2, "test").unwrap()
}

fn instructions(text: &str) -> Table {
    parse_table(text, 1, "test").unwrap()
}

const WC: &str = "backend,case,status,nodes,evaluations
bnb,k3-c1-small,optimal,54,111
greedy,k3-c1-small,heuristic,81,81
";

#[test]
fn identical_tables_pass() {
    let r = compare(&workcounts(WC), &workcounts(WC), Policy::Exact, false);
    assert!(r.passed(), "{:?}", r.failures);
    assert!(r.text.contains("ok        bnb/k3-c1-small"), "{}", r.text);
}

#[test]
fn exact_policy_fails_on_any_change_and_names_it() {
    let base = workcounts(WC);
    let more = workcounts(&WC.replace("optimal,54,111", "optimal,55,111"));
    let r = compare(&base, &more, Policy::Exact, false);
    assert_eq!(r.failures.len(), 1, "{:?}", r.failures);
    assert_eq!(
        r.failures[0],
        "bnb/k3-c1-small: REGRESSED: nodes 54 -> 55 (+1.852 %)"
    );

    let fewer = workcounts(&WC.replace("optimal,54,111", "optimal,54,100"));
    let r = compare(&base, &fewer, Policy::Exact, false);
    assert_eq!(
        r.failures,
        vec!["bnb/k3-c1-small: CHANGED: evaluations 111 -> 100 (-9.910 %)".to_string()]
    );

    let status = workcounts(&WC.replace("optimal,54,111", "time_limit,54,111"));
    let r = compare(&base, &status, Policy::Exact, false);
    assert_eq!(
        r.failures,
        vec!["bnb/k3-c1-small: CHANGED: status optimal -> time_limit".to_string()]
    );
}

#[test]
fn tolerance_policy_fails_only_above_the_tolerance() {
    let base = instructions("benchmark,instructions\nsolve/bnb/a,100000\nsolve/greedy/a,5000\n");
    let within = instructions("benchmark,instructions\nsolve/bnb/a,102900\nsolve/greedy/a,5000\n");
    assert!(compare(&base, &within, Policy::Tolerance(3.0), false).passed());

    let above = instructions("benchmark,instructions\nsolve/bnb/a,103100\nsolve/greedy/a,5000\n");
    let r = compare(&base, &above, Policy::Tolerance(3.0), false);
    assert_eq!(
        r.failures,
        vec![
            "solve/bnb/a: REGRESSED: instructions 100000 -> 103100 (+3.100 %), tolerance +3 %"
                .to_string()
        ]
    );
    assert!(r.text.contains("REGRESSED solve/bnb/a"), "{}", r.text);

    // Faster beyond the tolerance passes, with a note to refresh.
    let faster = instructions("benchmark,instructions\nsolve/bnb/a,50000\nsolve/greedy/a,5000\n");
    let r = compare(&base, &faster, Policy::Tolerance(3.0), false);
    assert!(r.passed());
    assert_eq!(r.notes.len(), 1);
    assert!(
        r.notes[0].starts_with("solve/bnb/a: improved"),
        "{:?}",
        r.notes
    );
}

#[test]
fn missing_and_new_rows_fail_unless_partial() {
    let base = instructions("benchmark,instructions\nsolve/bnb/a,100\nsolve/greedy/a,50\n");
    let only_bnb = instructions("benchmark,instructions\nsolve/bnb/a,100\n");
    let r = compare(&base, &only_bnb, Policy::Tolerance(3.0), false);
    assert_eq!(
        r.failures,
        vec!["solve/greedy/a: in the baseline but not measured".to_string()]
    );
    assert!(compare(&base, &only_bnb, Policy::Tolerance(3.0), true).passed());

    let extra =
        instructions("benchmark,instructions\nsolve/bnb/a,100\nsolve/greedy/a,50\nsolve/new/a,1\n");
    let r = compare(&base, &extra, Policy::Tolerance(3.0), true);
    assert_eq!(r.failures.len(), 1);
    assert!(r.failures[0].starts_with("solve/new/a: measured but not in the baseline"));
}

#[test]
fn malformed_tables_are_refused() {
    assert!(parse_table("", 1, "t").is_err());
    assert!(parse_table("benchmark\n", 1, "t").is_err());
    assert!(parse_table("benchmark,instructions\na,1,2\n", 1, "t").is_err());
    assert!(parse_table("benchmark,instructions\na,1\na,2\n", 1, "t").is_err());
    let wc = workcounts(WC);
    let ir = instructions("benchmark,instructions\nsolve/bnb/a,1\n");
    assert!(!compare(&wc, &ir, Policy::Exact, false).passed());
}

fn committed(name: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("benches/baseline")
        .join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Every backend × case of the subset (default features) is in both baselines.
#[test]
fn committed_baselines_cover_the_subset() {
    let wc = workcounts(&committed("workcounts.csv"));
    let ir = instructions(&committed("instructions.csv"));
    let all = cases::cases().unwrap();
    let ids: Vec<&str> = all.iter().map(|c| c.id).collect();
    assert_eq!(ids, cases::CASE_IDS);
    let mut expected = 0;
    for backend in cases::backend_names() {
        if backend == "milp-cbc" || backend == "milp-highs" {
            continue; // feature backends: criterion only, not gated
        }
        for case in all.iter().filter(|c| cases::runs_on(backend, c)) {
            expected += 1;
            let key = format!("{backend}/{}", case.id);
            let row = wc
                .rows
                .get(&key)
                .unwrap_or_else(|| panic!("{key} not in workcounts.csv"));
            assert_ne!(
                row[0], "error",
                "{key}: the baseline records a failed solve"
            );
            assert_eq!(
                ir.rows.contains_key(&format!("solve/{key}")),
                cases::instruction_benched(backend, case),
                "solve/{key}: instructions.csv and benches/instructions.rs disagree"
            );
        }
    }
    assert_eq!(wc.rows.len(), expected, "workcounts.csv has extra rows");
    assert!(ir.rows.keys().any(|k| k.starts_with("mission/bnb/")));
}

/// A bnb that solves twice fails the exact gate, naming only bnb.
#[test]
fn a_slower_backend_fails_the_work_count_gate() {
    let normal = workcounts(&cases::workcounts_with(&|_| false).unwrap());
    let again = workcounts(&cases::workcounts_with(&|_| false).unwrap());
    assert!(compare(&normal, &again, Policy::Exact, false).passed());

    let slow = workcounts(&cases::workcounts_with(&|b| b == "bnb").unwrap());
    let r = compare(&normal, &slow, Policy::Exact, false);
    assert!(!r.passed());
    let bnb_rows = normal.rows.keys().filter(|k| k.starts_with("bnb/")).count();
    assert!(bnb_rows > 0);
    assert_eq!(r.failures.len(), 2 * bnb_rows, "{:#?}", r.failures);
    for f in &r.failures {
        assert!(
            f.starts_with("bnb/") && f.contains("REGRESSED") && f.contains("(+100.000 %)"),
            "{f}"
        );
    }
}
