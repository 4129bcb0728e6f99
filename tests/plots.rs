//! Plots: the mission figures of a short recorded mission and the generic
//! comparison charts on degenerate inputs (empty, one point, constant, NaN).

use std::path::Path;

use castaway::planners::SolverConfig;
use castaway::report::plots::{
    distribution_svg, ecdf_svg, line_band_svg, performance_profile_svg, write_mission_plots,
    BandSeries,
};
use castaway::scenario::Scenario;
use castaway::sim::{run_mission, MissionLog, MissionOptions};

fn read_svg(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let head = text.trim_start();
    assert!(
        head.starts_with("<svg") || head.starts_with("<?xml"),
        "{} does not start as SVG: {:?}",
        path.display(),
        &head[..head.len().min(60)]
    );
    assert!(
        text.trim_end().ends_with("</svg>"),
        "{} is truncated",
        path.display()
    );
    text
}

fn count(hay: &str, needle: &str) -> usize {
    hay.matches(needle).count()
}

/// Number of `<text>` elements whose content starts with `prefix`.
fn texts_starting(svg: &str, prefix: &str) -> usize {
    svg.split("<text")
        .skip(1)
        .filter(|t| {
            t.split_once('>')
                .map(|(_, body)| body.trim_start().starts_with(prefix))
                .unwrap_or(false)
        })
        .count()
}

fn short_mission(steps: usize) -> (Scenario, MissionLog) {
    let loaded = Scenario::default()
        .prepare("default", Path::new("."))
        .expect("default scenario is valid");
    let solver = SolverConfig::resolve("greedy", Path::new("solvers")).expect("greedy solver");
    let out = run_mission(
        &loaded,
        &solver,
        MissionOptions {
            record: true,
            steps: Some(steps),
            ..Default::default()
        },
    )
    .expect("mission runs");
    (out.scenario, out.log.expect("recorded"))
}

#[test]
fn mission_plots_show_every_panel_footprint_and_track() {
    let (scenario, log) = short_mission(40);
    let n_agents = scenario.fleet.count as usize;
    let n_targets = scenario.castaways.positions.len();
    assert!(n_agents >= 1 && n_targets >= 1);
    let dir = tempfile::tempdir().unwrap();
    write_mission_plots(dir.path(), &scenario, &log).unwrap();

    let mission = read_svg(&dir.path().join("mission.svg"));
    // Overview plus snapshots at steps 0, 10, 20, 30, 40.
    assert_eq!(texts_starting(&mission, "full mission"), 1);
    for s in [0, 10, 20, 30, 40] {
        assert_eq!(
            texts_starting(&mission, &format!("step {s} (")),
            1,
            "snapshot title for step {s}"
        );
    }
    assert_eq!(texts_starting(&mission, "step "), 5);
    // One footprint outline per UAV per snapshot, in the UAV's colour, unless
    // clipped away: snapshot boxes are built to contain the footprints.
    for (i, colour) in ["#1F77B4", "#D62728"].iter().enumerate().take(n_agents) {
        let outlines = count(&mission, &format!("fill=\"none\" stroke=\"{colour}\""));
        assert_eq!(outlines, 5, "footprint outlines of UAV {i}");
    }
    // Legend names every castaway and UAV.
    for j in 0..n_targets {
        assert_eq!(texts_starting(&mission, &format!("castaway {j}")), 1);
    }
    for i in 0..n_agents {
        assert_eq!(texts_starting(&mission, &format!("UAV {i}")), 1);
    }
    // One 2σ ellipse per castaway per snapshot: 73-point closed polylines
    // (fewer points only if clipped by the panel border).
    let ellipse_like = mission
        .split("<polyline")
        .skip(1)
        .filter(|p| {
            let pts = p.split("points=\"").nth(1).unwrap_or("");
            let pts = pts.split('"').next().unwrap_or("");
            pts.split_whitespace().count() == 73
        })
        .count();
    assert!(
        ellipse_like >= n_targets,
        "expected at least {n_targets} unclipped ellipses, got {ellipse_like}"
    );

    let altitude = read_svg(&dir.path().join("altitude.svg"));
    assert_eq!(texts_starting(&altitude, "UAV altitude"), 1);
    assert_eq!(texts_starting(&altitude, "altitude floor 25 m"), 1);
    // One 41-point altitude line per UAV.
    let long_lines = altitude
        .split("<polyline")
        .skip(1)
        .filter(|p| {
            p.split("points=\"")
                .nth(1)
                .and_then(|s| s.split('"').next())
                .map(|s| s.split_whitespace().count() == 41)
                .unwrap_or(false)
        })
        .count();
    assert_eq!(long_lines, n_agents);

    let cov = read_svg(&dir.path().join("covariance.svg"));
    assert_eq!(texts_starting(&cov, "Covariance trace"), 1);
    assert_eq!(texts_starting(&cov, "Riccati floor"), 1);
    let cov_lines = cov
        .split("<polyline")
        .skip(1)
        .filter(|p| {
            p.split("points=\"")
                .nth(1)
                .and_then(|s| s.split('"').next())
                .map(|s| s.split_whitespace().count() == 41)
                .unwrap_or(false)
        })
        .count();
    assert_eq!(cov_lines, n_targets);
}

#[test]
fn mission_plots_of_an_empty_log_are_valid() {
    let dir = tempfile::tempdir().unwrap();
    write_mission_plots(dir.path(), &Scenario::default(), &MissionLog::default()).unwrap();
    for f in ["mission.svg", "altitude.svg", "covariance.svg"] {
        let svg = read_svg(&dir.path().join(f));
        assert!(texts_starting(&svg, "no data") >= 1, "{f}");
    }
}

#[test]
fn mission_plots_of_a_single_step_are_valid() {
    let (scenario, mut log) = short_mission(3);
    log.agents.retain(|r| r.step == 0);
    log.targets.retain(|r| r.step == 0);
    // A non-finite value must be skipped, not drawn or panicked on.
    log.targets[0].p_xx = f64::NAN;
    log.targets[0].trace_p = f64::INFINITY;
    let dir = tempfile::tempdir().unwrap();
    write_mission_plots(dir.path(), &scenario, &log).unwrap();
    let mission = read_svg(&dir.path().join("mission.svg"));
    assert!(!mission.contains("NaN"));
    assert_eq!(texts_starting(&mission, "step 0 ("), 1);
    for f in ["altitude.svg", "covariance.svg"] {
        assert!(!read_svg(&dir.path().join(f)).contains("NaN"), "{f}");
    }
}

fn degenerate_series() -> Vec<Vec<f64>> {
    vec![
        vec![],
        vec![1.0],
        vec![3.0, 3.0, 3.0],
        vec![f64::NAN],
        vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 2.0],
        vec![0.0, -1.0],
        vec![1e-300, 1e300],
    ]
}

#[test]
fn generic_charts_accept_degenerate_inputs() {
    let dir = tempfile::tempdir().unwrap();
    for (k, v) in degenerate_series().into_iter().enumerate() {
        let named = vec![("s".to_string(), v.clone())];
        for log in [false, true] {
            let p = dir.path().join(format!("dist-{k}-{log}.svg"));
            distribution_svg(&p, "t", "y", &named, log).unwrap();
            read_svg(&p);
            let band = vec![BandSeries {
                name: "b".into(),
                points: v
                    .iter()
                    .enumerate()
                    .map(|(i, &y)| (i as f64, y, y - 1.0, y + 1.0))
                    .collect(),
            }];
            let p = dir.path().join(format!("band-{k}-{log}.svg"));
            line_band_svg(&p, "t", "x", "y", &band, log).unwrap();
            read_svg(&p);
        }
        for vline in [None, Some(2.5), Some(f64::NAN)] {
            let p = dir.path().join(format!("ecdf-{k}.svg"));
            ecdf_svg(&p, "t", "x", &named, vline).unwrap();
            read_svg(&p);
        }
        let p = dir.path().join(format!("pp-{k}.svg"));
        performance_profile_svg(&p, "t", &named).unwrap();
        read_svg(&p);
    }
    // No series at all.
    let p = dir.path().join("empty.svg");
    distribution_svg(&p, "t", "y", &[], true).unwrap();
    assert!(texts_starting(&read_svg(&p), "no data") == 1);
    line_band_svg(&p, "t", "x", "y", &[], false).unwrap();
    assert!(texts_starting(&read_svg(&p), "no data") == 1);
    ecdf_svg(&p, "t", "x", &[], None).unwrap();
    assert!(texts_starting(&read_svg(&p), "no data") == 1);
    performance_profile_svg(&p, "t", &[]).unwrap();
    assert!(texts_starting(&read_svg(&p), "no data") == 1);
}

#[test]
fn generic_charts_draw_their_content() {
    let dir = tempfile::tempdir().unwrap();
    let series = vec![
        ("alpha".to_string(), vec![1.0, 1.0, 2.0, f64::INFINITY]),
        ("beta".to_string(), vec![1.5, 1.0, 1.0, 1.0]),
    ];
    let p = dir.path().join("pp.svg");
    performance_profile_svg(&p, "profile", &series).unwrap();
    let svg = read_svg(&p);
    assert_eq!(texts_starting(&svg, "alpha (1/4 failed)"), 1);
    assert_eq!(texts_starting(&svg, "beta"), 1);
    // τ runs from 1 to 2.2: the first tick label is 1.
    assert!(
        texts_starting(&svg, "1\n") >= 1 || svg.contains(">\n1\n<"),
        "τ = 1 tick"
    );

    let p = dir.path().join("ecdf.svg");
    ecdf_svg(
        &p,
        "sep",
        "distance [m]",
        &[("N=2".into(), vec![3.0, 4.0, f64::NAN])],
        Some(2.5),
    )
    .unwrap();
    let svg = read_svg(&p);
    assert_eq!(texts_starting(&svg, "N=2 (n=2)"), 1);
    assert_eq!(texts_starting(&svg, "reference 2.5"), 1);

    let p = dir.path().join("dist.svg");
    let many: Vec<f64> = (1..=100).map(f64::from).collect();
    distribution_svg(
        &p,
        "times",
        "µs",
        &[("a".into(), many), ("b".into(), vec![])],
        true,
    )
    .unwrap();
    let svg = read_svg(&p);
    assert_eq!(texts_starting(&svg, "n=100"), 1);
    assert_eq!(texts_starting(&svg, "no data"), 1);

    let p = dir.path().join("band.svg");
    let s = BandSeries {
        name: "C=3".into(),
        points: (1..=5)
            .map(|n| {
                (
                    f64::from(n),
                    1.0 / f64::from(n),
                    0.5 / f64::from(n),
                    2.0 / f64::from(n),
                )
            })
            .collect(),
    };
    line_band_svg(&p, "cov vs N", "N", "avg tr(P)", &[s], true).unwrap();
    let svg = read_svg(&p);
    assert_eq!(texts_starting(&svg, "C=3"), 1);
    assert_eq!(count(&svg, "<polygon"), 1, "one band");
}
