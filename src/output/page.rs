//! `index.html` of a run folder (issue 23): the run as a report
//! [`Document`] (title, the scenario's description, the summary metrics, the
//! mission plots) with the mission replay ([`crate::report::replay`]) under
//! it. Only what is the same on every run of the same scenario, solver and
//! seed goes on the page (no wall or CPU times, no dates), so the page is
//! byte-identical across runs like the CSV files.

use std::path::Path;

use crate::metrics::{AssociationMetrics, MissionMetrics};
use crate::report::document::{Document, Table};
use crate::report::markdown::{md_code, md_text, sig};
use crate::scenario::Scenario;

/// The page's report: `solver` is the planner's name, `dir` the folder
/// holding the plots.
pub(super) fn run_document(
    dir: &Path,
    scenario: &Scenario,
    solver: &str,
    seed: u64,
    m: &MissionMetrics,
) -> Document {
    let mut d = Document::new();
    d.heading(
        1,
        format!(
            "Run of {} with {}",
            md_code(&scenario.name),
            md_code(solver)
        ),
    );
    if !scenario.description.is_empty() {
        d.paragraph(md_text(&scenario.description));
    }
    let fleet = scenario.fleet.count;
    d.paragraph(format!(
        "Seed {seed}, {} steps of {} s, {} drones, {} castaways; the mission replay is under \
         the plots. Solve times are in \
         `summary.json` and `solves.csv`; they differ between runs, so this page leaves them out \
         and stays byte-identical for the same scenario, solver and seed.",
        m.steps, scenario.time.dt, fleet, m.targets
    ));
    d.heading(2, "Summary metrics");
    d.table(metrics_table(m));
    d.heading(2, "Plots");
    let mut big = Vec::new();
    for (alt, file) in [
        (
            "tracks, footprints and 2σ ellipses at snapshots",
            "mission.svg",
        ),
        ("drone altitudes over time", "altitude.svg"),
        ("tr(P) per castaway over time", "covariance.svg"),
    ] {
        match std::fs::metadata(dir.join(file)).map(|m| m.len()) {
            Ok(n) if n > MAX_EMBEDDED_SVG_BYTES => {
                big.push(format!("{} ({} MB)", md_code(file), sig(n as f64 / 1e6)))
            }
            _ => {
                d.figure(alt, file);
            }
        }
    }
    if !big.is_empty() {
        d.paragraph(format!(
            "Not embedded, as larger than {} MB (open them beside this page): {}.",
            MAX_EMBEDDED_SVG_BYTES / 1_000_000,
            big.join(", ")
        ));
    }
    d
}

/// Plots larger than this are named, not embedded: a page of a crowd mission
/// (`scenarios/scale/`, C = 10,000) would otherwise carry 60 MB of base64.
const MAX_EMBEDDED_SVG_BYTES: u64 = 12_000_000;

fn metrics_table(m: &MissionMetrics) -> Table {
    let mut t = Table::new(["metric", "value", "meaning"]);
    let mut row = |name: &str, value: String, meaning: &str| {
        t.row([md_code(name), value, md_text(meaning)]);
    };
    row(
        "avg_trace",
        sig(m.avg_trace),
        "mean fused tr(P) (4×4) over target-steps",
    );
    row("median_trace", sig(m.median_trace), "median of the same");
    row(
        "avg_trace_pos",
        sig(m.avg_trace_pos),
        "mean tr(P) of the position block (m²)",
    );
    row("rmse", sig(m.rmse), "position RMSE (m)");
    row(
        "median_error",
        sig(m.median_error),
        "median position error (m)",
    );
    row("nees_pos", sig(m.nees_pos), "mean position NEES (ideal 2)");
    row(
        "gospa",
        sig(m.gospa),
        "mean GOSPA per step (m; c = 10 m, p = 2)",
    );
    row(
        "lost_final",
        m.lost_final.to_string(),
        &lost_list(&m.lost_final_targets),
    );
    row(
        "lost_fraction",
        sig(m.lost_fraction),
        "share of target-steps lost (tr(P_xy) > 100 m² or error > 10 m)",
    );
    row(
        "reacquisitions",
        m.reacquisitions.to_string(),
        "lost → not lost transitions",
    );
    row(
        "min_separation",
        m.min_separation.map_or("–".into(), sig),
        "smallest distance between two drones (m)",
    );
    row("detections", m.detections.to_string(), "detections in all");
    row("solves", m.solves.to_string(), "planner solves");
    row(
        "fallbacks",
        m.fallbacks.to_string(),
        "solves whose fallback flew",
    );
    row(
        "status_counts",
        md_text(&statuses(m)),
        "solves by verified status",
    );
    row(
        "floor_ratio",
        sig(m.floor_ratio),
        "avg_trace / Riccati floor (steady-state tr(P) observed every step at the altitude floor)",
    );
    if let Some(a) = &m.association {
        association_rows(&mut row, a);
    }
    t
}

/// The rows of anonymous detections (`detection.identity = "unknown"`).
fn association_rows(row: &mut dyn FnMut(&str, String, &str), a: &AssociationMetrics) {
    row(
        "identity_switches",
        a.identity_switches.to_string(),
        "castaways matched to another track than before (CLEAR MOT, 3 m)",
    );
    row(
        "fragmentations",
        a.fragmentations.to_string(),
        "castaways matched at one step and not at the next",
    );
    row(
        "false_track_steps",
        a.false_track_steps.to_string(),
        "track-steps matched to no castaway",
    );
    row(
        "wrong_association_share",
        sig(a.wrong_association_share),
        "share of the updates' detection weight on a false alarm or another castaway",
    );
    row(
        "lost_final_unlabelled",
        a.lost_final_unlabelled.to_string(),
        "castaways no confident track covers at the final step, whatever its label",
    );
    row(
        "false_alarms",
        a.false_alarms.to_string(),
        "false alarms the drones reported",
    );
    row(
        "track_reinitiations",
        a.track_reinitiations.to_string(),
        "lost tracks restarted on a castaway no track was on (README, \"Clutter and data association\")",
    );
    row(
        "jpda_fallbacks",
        a.jpda_fallbacks.to_string(),
        "JPDA clusters over estimator.max_hypotheses, updated by PDA",
    );
}

/// "castaways lost at the final step: 3, 7" (at most 20 listed).
fn lost_list(targets: &[usize]) -> String {
    if targets.is_empty() {
        return "castaways lost at the final step".into();
    }
    let shown: Vec<String> = targets.iter().take(20).map(|j| j.to_string()).collect();
    let more = if targets.len() > 20 { ", …" } else { "" };
    format!(
        "castaways lost at the final step: {}{more}",
        shown.join(", ")
    )
}

fn statuses(m: &MissionMetrics) -> String {
    let v = serde_json::to_value(&m.status_counts).unwrap_or_default();
    v.as_object()
        .map(|o| {
            o.iter()
                .map(|(k, n)| format!("{k} {n}"))
                .collect::<Vec<_>>()
                .join(", ")
        })
        .unwrap_or_default()
}
