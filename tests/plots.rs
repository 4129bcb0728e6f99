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

// ---------------------------------------------------------------------------
// Every plot kind with adversarial data, checked as a picture would be.
// ---------------------------------------------------------------------------

/// Names that break naive SVG writers and layouts.
fn hostile_names() -> Vec<String> {
    let controls: String = (0u32..0x20)
        .chain([0x7f, 0x85, 0x2028, 0xfffe, 0xffff])
        .filter_map(char::from_u32)
        .collect();
    vec![
        "a solver with a very long name that keeps going and going past any legend column".into(),
        format!("ctl{controls}end"),
        "quotes \" and ' and & ampersand".into(),
        "line one\nline two\r\nthree\ttabbed".into(),
        "<script>alert(1)</script>".into(),
        "non-ASCII: Ελληνικά 日本語 👍 émigré".into(),
        "x".repeat(10_000),
        "bnb".into(),
        "exhaustive".into(),
        "]]><!-- -->".into(),
    ]
}

/// An SVG parsed and checked: well-formed XML, no element but the ones
/// plotters writes (no `<script>`), every text inside the canvas by a
/// conservative width estimate (0.62 em an ASCII character, 1 em any other),
/// and no control character in any text. Returns every text's content.
fn checked_svg(path: &Path) -> Vec<String> {
    let text = read_svg(path);
    let doc = roxmltree::Document::parse(&text)
        .unwrap_or_else(|e| panic!("{} is not well-formed XML: {e}", path.display()));
    let root = doc.root_element();
    let num = |n: roxmltree::Node, a: &str| -> f64 {
        n.attribute(a)
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{}: <{}> without {a}", path.display(), n.tag_name().name()))
    };
    let (w, h) = (num(root, "width"), num(root, "height"));
    let mut texts = Vec::new();
    for n in root.descendants().filter(|n| n.is_element()) {
        let tag = n.tag_name().name();
        assert!(
            ["svg", "rect", "text", "polyline", "polygon", "circle", "line", "path"].contains(&tag),
            "{}: unexpected element <{tag}>",
            path.display()
        );
        if tag != "text" {
            continue;
        }
        let content: String = n.text().unwrap_or("").trim().to_string();
        assert!(
            !content.chars().any(|c| c.is_control()),
            "{}: control character in {content:?}",
            path.display()
        );
        let size = num(n, "font-size");
        let width = castaway::report::plots::text_width_px(&content, size);
        let (x, y) = (num(n, "x"), num(n, "y"));
        let rotated = n
            .attribute("transform")
            .is_some_and(|t| t.contains("rotate"));
        // Along the text's direction: its anchor decides where it extends.
        let (pos, extent) = if rotated { (y, h) } else { (x, w) };
        let (from, to) = match n.attribute("text-anchor") {
            Some("middle") => (pos - width / 2.0, pos + width / 2.0),
            Some("end") => (pos - width, pos),
            _ if rotated
                && n.attribute("transform")
                    .is_some_and(|t| t.contains("rotate(270")) =>
            {
                (pos - width, pos)
            }
            _ => (pos, pos + width),
        };
        assert!(
            from >= -1.0 && to <= extent + 1.0,
            "{}: text {content:?} ({size} px, ~{width:.0} px) spans {from:.0}..{to:.0} of 0..{extent}",
            path.display()
        );
        texts.push(content);
    }
    texts
}

fn has(texts: &[String], needle: &str) -> bool {
    texts.iter().any(|t| t.contains(needle))
}

#[test]
fn every_plot_kind_survives_adversarial_data() {
    let dir = tempfile::tempdir().unwrap();
    let names = hostile_names();
    // Ten series over a wide log range; "exhaustive" (index 8) exactly over
    // "bnb" (index 7); an empty one.
    let values = |k: usize| -> Vec<f64> {
        if k == 3 {
            return vec![];
        }
        let k = if k == 8 { 7 } else { k };
        (0..12)
            .map(|i| 10f64.powi(i - 4) * (1.0 + k as f64))
            .collect()
    };
    let named: Vec<(String, Vec<f64>)> = names
        .iter()
        .enumerate()
        .map(|(k, n)| (n.clone(), values(k)))
        .collect();
    let mut all: Vec<(String, Vec<String>)> = Vec::new();
    let title = format!("Title {}", names.join(" | "));

    // Lines with bands on a discrete x axis (fleet sizes 1, 2, 4, 8).
    let bands: Vec<BandSeries> = named
        .iter()
        .map(|(n, v)| BandSeries {
            name: n.clone(),
            points: v
                .iter()
                .take(4)
                .zip([1.0, 2.0, 4.0, 8.0])
                // y from 100 up: no y tick reads like an x tick.
                .map(|(&y, x)| (x, 100.0 + 1e3 * y, 100.0 + 5e2 * y, 100.0 + 2e3 * y))
                .collect(),
        })
        .collect();
    for log in [true, false] {
        let p = dir.path().join(format!("band-{log}.svg"));
        line_band_svg(&p, &title, &names[1], &names[6], &bands, log).unwrap();
        let t = checked_svg(&p);
        // Ticks on the data: 1, 2, 4, 8 drones, not 6.
        for v in ["1", "2", "4", "8"] {
            assert!(t.iter().any(|s| s == v), "band-{log}: no tick {v}: {t:?}");
        }
        assert!(
            !t.iter().any(|s| s == "6" || s == "1.5"),
            "band-{log}: {t:?}"
        );
        all.push((format!("band-{log}"), t));
    }
    let p = dir.path().join("ecdf.svg");
    ecdf_svg(&p, &title, &names[4], &named, Some(2.5)).unwrap();
    all.push(("ecdf".into(), checked_svg(&p)));
    let p = dir.path().join("profile.svg");
    let ratios: Vec<(String, Vec<f64>)> = named
        .iter()
        .map(|(n, v)| (n.clone(), v.iter().map(|x| 1.0 + x.log10().abs()).collect()))
        .collect();
    performance_profile_svg(&p, &title, &ratios).unwrap();
    all.push(("profile".into(), checked_svg(&p)));
    for log in [true, false] {
        let p = dir.path().join(format!("dist-{log}.svg"));
        distribution_svg(&p, &title, &names[0], &named, log).unwrap();
        all.push((format!("dist-{log}"), checked_svg(&p)));
        let p = dir.path().join(format!("grouped-{log}.svg"));
        let groups: Vec<(String, Vec<Vec<f64>>)> = names
            .iter()
            .take(4)
            .map(|g| (g.clone(), (0..names.len()).map(values).collect()))
            .collect();
        castaway::report::plots::grouped_distribution_svg(
            &p, &title, &names[5], &groups, &names, log,
        )
        .unwrap();
        all.push((format!("grouped-{log}"), checked_svg(&p)));
    }

    // The mission plots, the paths side by side and tr(P) per solver, of a
    // scenario with a hostile name, two solvers identical by construction.
    let (mut scenario, log) = short_mission(20);
    scenario.name = names.join(" ");
    let mission_dir = dir.path().join("mission");
    std::fs::create_dir(&mission_dir).unwrap();
    write_mission_plots(&mission_dir, &scenario, &log).unwrap();
    for f in ["mission.svg", "altitude.svg", "covariance.svg"] {
        all.push((f.into(), checked_svg(&mission_dir.join(f))));
    }
    let runs: Vec<(String, &MissionLog)> = vec![(names[8].clone(), &log), (names[7].clone(), &log)];
    let p = dir.path().join("paths.svg");
    castaway::report::plots::write_paths_side_by_side(&p, &scenario, &runs).unwrap();
    let t = checked_svg(&p);
    assert!(has(&t, "identical to exhaustive"), "paths: {t:?}");
    all.push(("paths".into(), t));
    let p = dir.path().join("covariance_time.svg");
    castaway::report::plots::write_covariance_by_solver_svg(&p, &scenario, &runs).unwrap();
    let t = checked_svg(&p);
    assert!(
        has(&t, "bnb (identical to exhaustive"),
        "covariance_time: {t:?}"
    );
    all.push(("covariance_time".into(), t));

    for (kind, t) in &all {
        // Escaped, not injected: the script tag is text (roxmltree found no
        // <script> element above), wherever the name is drawn in full.
        assert!(!t.iter().any(|s| s.contains('\u{fffe}')), "{kind}");
    }
    // The hidden series is noted wherever series are drawn as lines.
    for kind in ["band-true", "band-false", "ecdf", "profile"] {
        let t = &all.iter().find(|(k, _)| k == kind).unwrap().1;
        assert!(
            has(t, "bnb (identical to") || has(t, "exhaustive (identical to bnb"),
            "{kind}: {t:?}"
        );
        assert!(has(t, "(no data)"), "{kind}: empty series not noted: {t:?}");
    }
    // Keep the files for a look (PLOTS_OUT=folder).
    if let Ok(out) = std::env::var("PLOTS_OUT") {
        let out = Path::new(&out);
        std::fs::create_dir_all(out).unwrap();
        for e in std::fs::read_dir(dir.path())
            .unwrap()
            .chain(std::fs::read_dir(&mission_dir).unwrap())
        {
            let e = e.unwrap();
            if e.path().extension().is_some_and(|x| x == "svg") {
                std::fs::copy(e.path(), out.join(e.file_name())).unwrap();
            }
        }
    }
}

/// The short mission's castaways copied `copies` times over (copy k shifted
/// by (k mod 3)·0.01 m, numbered after the originals): a crowd of the same
/// shape.
fn crowd_log(copies: usize) -> (Scenario, MissionLog) {
    let (scenario, mut log) = short_mission(20);
    let c = scenario.castaways.positions.len();
    let originals = log.targets.clone();
    for k in 1..copies {
        log.targets.extend(originals.iter().map(|r| {
            let mut r = r.clone();
            r.target += k * c;
            r.x_true += 0.01 * (k % 3) as f64;
            r
        }));
    }
    (scenario, log)
}

#[test]
fn crowd_plots_aggregate_and_say_so() {
    use castaway::report::plots::CROWD_CASTAWAYS;
    let c = crowd_log(1).0.castaways.positions.len();
    let small = CROWD_CASTAWAYS / c; // at most CROWD_CASTAWAYS castaways
    let big = small + 1;
    let svgs = |copies: usize| {
        let (scenario, log) = crowd_log(copies);
        let dir = tempfile::tempdir().unwrap();
        write_mission_plots(dir.path(), &scenario, &log).unwrap();
        let read = |f: &str| read_svg(&dir.path().join(f));
        (read("mission.svg"), read("covariance.svg"))
    };
    // Up to the threshold: one legend entry per castaway, no density view.
    let (mission, cov) = svgs(small);
    assert_eq!(
        texts_starting(&mission, &format!("castaway {}", small * c - 1)),
        1
    );
    assert!(!mission.contains("density view") && !cov.contains("density view"));
    // Above it: no castaway in the legend, the view named in both titles.
    let (mission, cov) = svgs(big);
    assert_eq!(texts_starting(&mission, "castaway 0"), 0);
    let note = format!("density view: {} castaways &gt; {CROWD_CASTAWAYS}", big * c);
    assert_eq!(count(&mission, &note), 1, "{note}");
    assert_eq!(texts_starting(&cov, "tr(P) quantiles over castaways"), 1);
    assert_eq!(count(&cov, "<polygon"), 2, "two quantile bands");
    // The snapshot at step 0 counts every castaway once: the copies lie
    // within a few centimetres, so each original's cell holds `big` of them.
    assert_eq!(
        texts_starting(
            &mission,
            &format!("step 0 (t = 0 s): most {big} castaways per")
        ),
        1
    );
    // The figures do not grow with the crowd: ten times the castaways,
    // the same cells and quantile lines.
    let (mission10, cov10) = svgs(10 * big);
    assert!(mission10.len() < mission.len() + mission.len() / 10);
    assert!(cov10.len() < cov.len() + cov.len() / 10);
}
