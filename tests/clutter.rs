//! Clutter and anonymous detections (README "Clutter and data association"):
//! the clutter draws are Poisson in the footprint and come from their own
//! stream, so switching clutter on moves no truth and no true detection;
//! without clutter and with castaways far apart, the associators return the
//! known-identity fusion; the settings refuse what makes no sense.

use std::path::Path;

use castaway::estimate::kalman::Estimate;
use castaway::estimate::{Association, FusionMode};
use castaway::model::camera::Identity;
use castaway::planners::SolverConfig;
use castaway::scenario::Scenario;
use castaway::sim::phases::{
    association_settings, clutter, fuse, fuse_anonymous, scans, AnonymousScans, Detections, Models,
};
use castaway::sim::{run_mission, Mission, MissionLog, MissionOptions};
use nalgebra::{Matrix4, Vector4};

fn greedy() -> SolverConfig {
    SolverConfig::resolve("greedy", Path::new("solvers")).unwrap()
}

/// The models of the default mission (sensor, filter).
fn models() -> Models {
    let loaded = Scenario::default()
        .prepare("default", Path::new("."))
        .unwrap();
    Mission::new(&loaded, &greedy(), &MissionOptions::default())
        .unwrap()
        .models()
        .clone()
}

#[test]
fn clutter_counts_are_poisson_with_the_footprint_mean_and_points_lie_in_it() {
    let sensor = models().sensor;
    let z = 40.0;
    let (lx, ly) = sensor.half_extent(z);
    let density = 0.01;
    let mean = density * 4.0 * lx * ly;
    let positions = [[100.0, -50.0, z]];
    let steps = 4000;
    let counts: Vec<f64> = (0..steps)
        .map(|step| {
            let c = clutter(&positions, &[true], &sensor, density, 7, step);
            for p in &c[0] {
                assert!((p[0] - 100.0).abs() <= lx && (p[1] + 50.0).abs() <= ly);
            }
            c[0].len() as f64
        })
        .collect();
    let n = steps as f64;
    let m = counts.iter().sum::<f64>() / n;
    let var = counts.iter().map(|c| (c - m).powi(2)).sum::<f64>() / (n - 1.0);
    // Four standard errors of the mean; the variance of a Poisson is its mean.
    assert!((m - mean).abs() < 4.0 * (mean / n).sqrt(), "{m} vs {mean}");
    assert!(
        (var / mean - 1.0).abs() < 0.1,
        "variance {var}, mean {mean}"
    );
}

#[test]
fn clutter_is_seeded_per_drone_and_step_and_off_when_it_should_be() {
    let sensor = models().sensor;
    let two = [[0.0, 0.0, 40.0], [50.0, 0.0, 60.0]];
    let a = clutter(&two, &[true, true], &sensor, 0.01, 3, 12);
    assert_eq!(a, clutter(&two, &[true, true], &sensor, 0.01, 3, 12));
    assert_ne!(a, clutter(&two, &[true, true], &sensor, 0.01, 3, 13));
    assert_ne!(a, clutter(&two, &[true, true], &sensor, 0.01, 4, 12));
    // Drone 0 climbing changes its own clutter only.
    let climbed = [[0.0, 0.0, 90.0], two[1]];
    let b = clutter(&climbed, &[true, true], &sensor, 0.01, 3, 12);
    assert_eq!(a[1], b[1]);
    assert!(clutter(&two, &[true, true], &sensor, 0.0, 3, 12)
        .iter()
        .all(Vec::is_empty));
    let silent = clutter(&two, &[false, true], &sensor, 0.01, 3, 12);
    assert!(silent[0].is_empty());
    assert_eq!(silent[1], a[1]);
}

fn anonymous_mission(density: f64, association: Association) -> MissionLog {
    let mut s = Scenario::default();
    s.time.steps = 40;
    s.clustering.cover_all = true;
    s.detection.identity = Identity::Unknown;
    s.detection.clutter_density = density;
    s.estimator.association = association;
    let loaded = s.prepare("anonymous", Path::new(".")).unwrap();
    let opts = MissionOptions {
        record: true,
        ..Default::default()
    };
    run_mission(&loaded, &greedy(), opts).unwrap().log.unwrap()
}

#[test]
fn switching_clutter_on_moves_no_truth_and_no_true_detection() {
    let clean = anonymous_mission(0.0, Association::Jpda);
    let cluttered = anonymous_mission(0.01, Association::Jpda);
    let truth = |l: &MissionLog| -> Vec<(usize, usize, f64, f64)> {
        l.targets
            .iter()
            .map(|r| (r.step, r.target, r.x_true, r.y_true))
            .collect()
    };
    assert_eq!(truth(&clean), truth(&cluttered));
    // The first flight is planned from the cue alone, so the drones are
    // where they were and the step-1 detections are the same draws.
    let first = |l: &MissionLog| -> Vec<(usize, usize, f64, f64)> {
        l.measurements
            .iter()
            .filter(|m| m.step == 1)
            .map(|m| (m.agent, m.target, m.y_x, m.y_y))
            .collect()
    };
    assert!(!first(&clean).is_empty());
    assert_eq!(first(&clean), first(&cluttered));
    // And the estimates do differ: clutter reached the trackers.
    let estimates = |l: &MissionLog| -> Vec<f64> { l.targets.iter().map(|r| r.x_est).collect() };
    assert_ne!(estimates(&clean), estimates(&cluttered));
}

/// Three castaways 12 m apart under one drone at 80 m, well-known priors:
/// each detection falls in its own track's gate only.
fn separated_step() -> (Vec<Estimate>, Detections, [[f64; 3]; 1]) {
    let truths = [[0.0, 0.0], [12.0, 3.0], [-6.0, 10.0]];
    let priors: Vec<Estimate> = truths
        .iter()
        .map(|t| Estimate {
            mean: Vector4::new(t[0] + 0.3, t[1] - 0.2, 0.1, 0.0),
            cov: Matrix4::from_diagonal(&Vector4::new(0.5, 0.5, 0.2, 0.2)),
        })
        .collect();
    let sigma = models().sensor.sigma(80.0);
    let detections = Detections {
        per_target: truths
            .iter()
            .enumerate()
            .map(|(j, t)| {
                if j == 2 {
                    Vec::new() // missed: the miss must be handled alike too
                } else {
                    vec![(0, [t[0] + 0.1, t[1] - 0.05], sigma)]
                }
            })
            .collect(),
        counts: vec![1, 1, 0],
    };
    (priors, detections, [[2.0, 4.0, 80.0]])
}

#[test]
fn without_clutter_far_apart_castaways_fuse_as_with_known_identities() {
    let models = models();
    let (priors, detections, positions) = separated_step();
    let scan = scans(&detections, &[Vec::new()]);
    for fusion in [FusionMode::Ci, FusionMode::Centralized] {
        for negative in [false, true] {
            let mut estimator = Scenario::default().estimator;
            estimator.fusion = fusion;
            estimator.negative_information = negative;
            let known = fuse(
                &priors,
                &detections,
                &positions,
                &[true],
                &estimator,
                &models,
            );
            for (method, tol) in [
                (Association::Nn, 1e-12),
                (Association::Gnn, 1e-12),
                // The mixture keeps a weight of order 1e-9 (the clutter
                // floor) on "none is mine".
                (Association::Pda, 1e-6),
                (Association::Jpda, 1e-6),
            ] {
                estimator.association = method;
                let settings = association_settings(&estimator, 0.0);
                let anonymous = AnonymousScans {
                    scans: &scan,
                    settings: &settings,
                    owners: &[0, 1, 2],
                };
                let outcome = fuse_anonymous(
                    &priors,
                    &anonymous,
                    &positions,
                    &[true],
                    &estimator,
                    &models,
                );
                let stats = &outcome.stats;
                assert_eq!(stats.updates, 2, "{method:?}");
                assert!(stats.wrong_weight < 1e-6, "{method:?}");
                assert!(outcome.unexplained.is_empty(), "{method:?}");
                for (k, a) in known.iter().zip(&outcome.fused) {
                    let d = (k.mean - a.mean).amax().max((k.cov - a.cov).amax());
                    assert!(d < tol, "{fusion:?} {negative} {method:?}: {d}");
                }
            }
        }
    }
}

#[test]
fn the_association_settings_are_validated_naming_the_field() {
    let refused = |text: &str, field: &str| {
        let s = Scenario::from_toml_str(text, "bad.toml").expect("parses");
        let e = s.validate("bad.toml").expect_err(text).to_string();
        assert!(e.contains("bad.toml") && e.contains(field), "{e}");
    };
    refused(
        "[detection]\nclutter_density = 0.001\n",
        "detection.clutter_density",
    );
    refused(
        "[detection]\nidentity = \"unknown\"\nclutter_density = 0.5\n",
        "detection.clutter_density",
    );
    refused(
        "[detection]\nidentity = \"unknown\"\nclutter_density = -1e-3\n",
        "detection.clutter_density",
    );
    refused(
        "[estimator]\ngate_probability = 0.2\n",
        "estimator.gate_probability",
    );
    refused(
        "[estimator]\nmax_hypotheses = 0\n",
        "estimator.max_hypotheses",
    );
    let e = Scenario::from_toml_str("[estimator]\nassociation = \"mht\"\n", "bad.toml")
        .expect_err("unknown method")
        .to_string();
    assert!(e.contains("bad.toml") && e.contains("association"), "{e}");
    let ok = "[detection]\nidentity = \"unknown\"\nclutter_density = 0.001\n";
    Scenario::from_toml_str(ok, "ok.toml")
        .unwrap()
        .validate("ok.toml")
        .unwrap();
}

#[test]
fn the_clutter_scenarios_fly_the_documented_moderate_sea() {
    for file in [
        "scenarios/clutter/paper-showcase-robust-clutter.toml",
        "scenarios/clutter/paper-base-robust-clutter.toml",
    ] {
        let s = Scenario::load(Path::new(file)).unwrap().scenario;
        assert_eq!(
            s.detection.clutter_density,
            castaway::model::camera::MODERATE_SEA_CLUTTER_DENSITY,
            "{file}"
        );
        assert_eq!(s.detection.identity, Identity::Unknown, "{file}");
    }
}
