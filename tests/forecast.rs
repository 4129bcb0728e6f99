//! The `[forecast]` table and `estimator.motion = "drift-aware"` (issue 27):
//! the default forecast is the scenario's own sea; perturbations draw from
//! their own streams (the truth never moves) with the stated magnitudes;
//! bad values are refused naming the file, the field and the range; and the
//! filter, the clustering and the MPC evaluator predict the same means.

use std::path::Path;

use castaway::estimate::motion::Motion;
use castaway::planners::SolverConfig;
use castaway::scenario::{ForecastConfig, LoadedScenario, Scenario, ScenarioError};
use castaway::sim::{run_mission, MissionOptions};
use nalgebra::Vector4;

fn load(text: &str) -> Result<LoadedScenario, ScenarioError> {
    Scenario::load_text_with_overrides(text, Path::new("forecast-test.toml"), &[])
}

const BASE: &str = "[time]\nsteps = 40\n[seeds]\nmaster = 5\n";

#[test]
fn the_default_forecast_is_the_scenarios_own_sea() {
    let s = load(BASE).unwrap().scenario;
    assert!(s.forecast.is_default());
    let f = s.forecast.forecast_sea(&s.sea, s.datum(), s.seeds.master);
    assert_eq!(f, s.sea);
    // Not written when unset, so scenarios without it serialise as before.
    assert!(!s.to_toml().contains("[forecast"));
    assert!(!s.resolved_toml().contains("[forecast]"));
}

#[test]
fn perturbations_have_their_magnitudes_and_never_move_the_truth() {
    // Eight sources, so that a shared or skipped draw shows in the signs.
    let waves: Vec<String> = (0..8)
        .map(|i| {
            format!(
                "{{ origin = [{}.0, {}.0], height = 3.0, decay = 0.01, wavelength = 25.0 }}",
                40 * i,
                300 - 30 * i
            )
        })
        .collect();
    let sea = format!("{BASE}[sea]\nwaves = [{}]\n", waves.join(", "));
    let plain = load(&sea).unwrap().scenario;
    let text = format!(
        "{sea}[forecast]\namplitude_error = 0.2\ndirection_error_deg = 15.0\ncurrent_bias = 0.3\n"
    );
    let s = load(&text).unwrap().scenario;
    assert_eq!(s.truth_trajectories(None), plain.truth_trajectories(None));
    let c = s.datum();
    let f = s.forecast.forecast_sea(&s.sea, c, s.seeds.master);
    for (w, t) in f.waves.iter().zip(&s.sea.waves) {
        let ratio = w.height / t.height;
        assert!(
            (ratio - 1.2).abs() < 1e-12 || (ratio - 0.8).abs() < 1e-12,
            "{ratio}"
        );
        let (a, b) = (
            [w.origin[0] - c[0], w.origin[1] - c[1]],
            [t.origin[0] - c[0], t.origin[1] - c[1]],
        );
        assert!((a[0].hypot(a[1]) - b[0].hypot(b[1])).abs() < 1e-9);
        let turn = (a[1].atan2(a[0]) - b[1].atan2(b[0])).to_degrees();
        let turn = (turn + 540.0) % 360.0 - 180.0;
        assert!((turn.abs() - 15.0).abs() < 1e-9, "{turn}");
    }
    let dc = [
        f.current[0] - s.sea.current[0],
        f.current[1] - s.sea.current[1],
    ];
    assert!((dc[0].hypot(dc[1]) - 0.3).abs() < 1e-12);
    // Each perturbation has its own stream: changing one magnitude keeps the
    // other's draws.
    let only_amp = load(&format!("{sea}[forecast]\namplitude_error = 0.2\n"))
        .unwrap()
        .scenario;
    let g = only_amp
        .forecast
        .forecast_sea(&only_amp.sea, c, only_amp.seeds.master);
    for (a, b) in g.waves.iter().zip(&f.waves) {
        assert_eq!(a.height, b.height);
    }
    // Omitted sources are gone; an explicit sea is the base.
    let omit = load(&format!("{BASE}[forecast]\nomit_waves = [1, 2]\n"))
        .unwrap()
        .scenario;
    let o = omit.forecast.forecast_sea(&omit.sea, c, 5);
    assert_eq!(o.waves, vec![omit.sea.waves[0].clone()]);
    let explicit = load(&format!(
        "{BASE}[forecast.sea]\nwaves = [{{ origin = [1.0, 2.0], height = 1.0, decay = 0.01, wavelength = 20.0 }}]\n"
    ))
    .unwrap()
    .scenario;
    let e = explicit.forecast.forecast_sea(&explicit.sea, c, 5);
    assert_eq!(e.waves.len(), 1);
    assert_eq!(e.waves[0].origin, [1.0, 2.0]);
}

#[test]
fn bad_forecast_values_name_the_file_the_field_and_the_range() {
    for (body, field, range) in [
        ("amplitude_error = 1.5", "forecast.amplitude_error", "[0, 1]"),
        ("direction_error_deg = -1.0", "forecast.direction_error_deg", "[0, 90]"),
        ("current_bias = 11.0", "forecast.current_bias", "[0, 10]"),
        ("wind_speed_error = 2.0", "forecast.wind_speed_error", "[0, 1]"),
        ("wind_direction_error_deg = 200.0", "forecast.wind_direction_error_deg", "[0, 180]"),
        ("stated_drift_std = -0.1", "forecast.stated_drift_std", "[0, 10]"),
        ("error_time = 0.0", "forecast.error_time", "(0, 1000000]"),
        ("omit_waves = [3]", "forecast.omit_waves[0]", "0..3"),
        (
            "sea = { waves = [{ origin = [0.0, 0.0], height = 60.0, decay = 0.0, wavelength = 20.0 }] }",
            "forecast.sea.waves[0].height",
            "[0, 50]",
        ),
    ] {
        let err = load(&format!("{BASE}[forecast]\n{body}\n")).unwrap_err().to_string();
        assert!(err.contains("forecast-test.toml"), "{body}: {err}");
        assert!(err.contains(field), "{body}: {err}");
        assert!(err.contains(range), "{body}: {err}");
    }
    let err = load(&format!("{BASE}[forecast]\nno_such = 1\n"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("no_such"), "{err}");
    let err = load(&format!("{BASE}[estimator]\nresidual = \"cv\"\n"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("residual"), "{err}");
}

fn drift_aware(extra: &str) -> LoadedScenario {
    let text = std::fs::read_to_string("scenarios/paper-showcase-robust.toml")
        .unwrap()
        .replace(
            "motion = \"random-walk\"",
            &format!("motion = \"drift-aware\"\n{extra}"),
        );
    let mut l = Scenario::load_text_with_overrides(
        &text,
        Path::new("scenarios/paper-showcase-robust.toml"),
        &[],
    )
    .unwrap();
    l.scenario.time.steps = 30;
    l
}

/// The K-step prediction of the filter's model, from step `step`.
fn chain(motion: &Motion, mean: [f64; 4], step: usize, k: usize) -> Vec<[f64; 2]> {
    let mut m = Vector4::from_row_slice(&mean);
    (0..k)
        .map(|s| {
            m = motion.predict_mean(&m, step + s);
            [m[0], m[1]]
        })
        .collect()
}

#[test]
fn the_mpc_evaluator_predicts_the_filters_means_bit_for_bit() {
    for residual in ["", "residual = \"damped\""] {
        let loaded = drift_aware(residual);
        let (motion, _) = loaded.scenario.motion();
        assert!(motion.field.is_some());
        let solver = SolverConfig::resolve("bnb", Path::new("solvers")).unwrap();
        let out = run_mission(
            &loaded,
            &solver,
            MissionOptions {
                capture_every: Some(1),
                ..Default::default()
            },
        )
        .unwrap();
        assert!(out.problems.len() >= 30, "{}", out.problems.len());
        let mut moved = 0usize;
        for p in &out.problems {
            let ev = p.evaluator().unwrap();
            assert_eq!(p.kalman, motion.kalman);
            for (j, t) in p.targets.iter().enumerate() {
                assert!(t.drift.is_some());
                let want = chain(&motion, t.mean, p.step, p.horizon);
                for (k, w) in want.iter().enumerate() {
                    assert_eq!(ev.predicted_mean(k + 1, j), *w, "step {} k {k}", p.step);
                }
                let linear = p.kalman.predict_mean(&t.mean_vector());
                if [linear[0], linear[1]] != want[0] {
                    moved += 1;
                }
            }
        }
        // The drift moves the prediction (the check above is not vacuous).
        assert!(moved > 0);
    }
}

#[test]
fn linear_models_carry_no_drift() {
    let loaded = Scenario::load(Path::new("scenarios/paper-showcase-robust.toml")).unwrap();
    let (motion, v0) = loaded.scenario.motion();
    assert!(motion.field.is_none() && v0.is_none());
    let mut l = loaded;
    l.scenario.time.steps = 5;
    let solver = SolverConfig::resolve("bnb", Path::new("solvers")).unwrap();
    let out = run_mission(
        &l,
        &solver,
        MissionOptions {
            capture_every: Some(1),
            ..Default::default()
        },
    )
    .unwrap();
    assert!(out
        .problems
        .iter()
        .all(|p| p.targets.iter().all(|t| t.drift.is_none())));
    let _ = ForecastConfig::default();
}
