//! Invariants of the filter, the fusion and the exhaustive search (proptest;
//! regressions are committed under `proptest-regressions/`).

use castaway::estimate::fusion::covariance_intersection;
use castaway::estimate::kalman::{is_spd, Estimate, KalmanModel};
use castaway::model::camera::Sensor;
use castaway::model::uav::UavModel;
use castaway::planners::exhaustive::Exhaustive;
use castaway::planners::lattice::{Lattice, LatticeSettings};
use castaway::planners::{Budget, PlanStatus, Planner};
use castaway::problem::{OtherPlan, Problem, TargetPrior};
use castaway::scenario::{CameraConfig, DetectionConfig, UavConfig};
use nalgebra::{Matrix4, Vector4};
use proptest::prelude::*;

/// A random SPD matrix L·Lᵀ + εI from 10 lower-triangular entries.
fn spd() -> impl Strategy<Value = Matrix4<f64>> {
    (
        prop::collection::vec(-2.0f64..2.0, 10),
        prop::collection::vec(0.05f64..3.0, 4),
    )
        .prop_map(|(off, diag)| {
            let mut l = Matrix4::zeros();
            let mut it = off.into_iter();
            for i in 0..4 {
                l[(i, i)] = diag[i];
                for j in 0..i {
                    l[(i, j)] = it.next().unwrap_or(0.0);
                }
            }
            l * l.transpose() + Matrix4::identity() * 1e-6
        })
}

fn estimate() -> impl Strategy<Value = Estimate> {
    (spd(), prop::collection::vec(-10.0f64..10.0, 4)).prop_map(|(cov, m)| Estimate {
        mean: Vector4::from_row_slice(&m),
        cov,
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn covariance_stays_spd_under_any_update_sequence(
        p0 in spd(),
        steps in prop::collection::vec((any::<bool>(), 1e-6f64..100.0, -50.0f64..50.0, -50.0f64..50.0), 1..60),
    ) {
        let kf = KalmanModel::new(1.0, 1.0);
        let mut e = Estimate { mean: Vector4::zeros(), cov: p0 };
        let mut p_fast = p0;
        for (observe, r2, yx, yy) in steps {
            e = kf.predict(&e);
            p_fast = kf.predict_cov(&p_fast);
            if observe {
                e = kf.update(&e, [yx, yy], r2);
                p_fast = kf.update_cov(&p_fast, r2);
            }
            prop_assert!(is_spd(&e.cov), "Joseph form lost SPD: {}", e.cov);
            prop_assert!(is_spd(&p_fast), "standard form lost SPD: {}", p_fast);
        }
    }

    /// From a diagonal prior (as every filter here starts), the position-velocity
    /// correlation stays non-negative (prediction adds a·P_vv and Q_pv ≥ 0, an
    /// update scales it by r/(P_xx + r)), so a step without observation never
    /// shrinks the position block's trace, whatever the motion model: `cv`,
    /// `random-walk` and `damped`, over their parameter ranges. With `cv` the
    /// whole trace never shrinks either (its velocity block only grows); with
    /// `random-walk` and `damped` the velocity block relaxes toward its
    /// stationary value, so the whole trace may fall when the prior's velocity
    /// variance lies above it. (From an arbitrary SPD matrix with negative
    /// correlation the position trace can fall: a target moving toward its estimate.)
    #[test]
    fn unobserved_trace_never_shrinks(
        diag in prop::collection::vec(1e-3f64..10.0, 4),
        dt in 0.1f64..5.0,
        model in 0usize..3,
        a in 0.0f64..3.0,
        tau in 0.05f64..100.0,
        steps in prop::collection::vec((any::<bool>(), 1e-6f64..100.0), 1..60),
    ) {
        let kf = match model {
            0 => KalmanModel::new(dt, a),
            1 => KalmanModel::random_walk(dt, a.max(1e-3)),
            _ => KalmanModel::damped(dt, tau, a.max(1e-3)),
        };
        let pos_trace = |p: &Matrix4<f64>| p[(0, 0)] + p[(1, 1)];
        let mut p = Matrix4::from_diagonal(&Vector4::from_row_slice(&diag));
        for (observe, r2) in steps {
            let predicted = kf.predict_cov(&p);
            prop_assert!(
                pos_trace(&predicted) >= pos_trace(&p) * (1.0 - 1e-12),
                "model {}: position trace {} < {}", model, pos_trace(&predicted), pos_trace(&p)
            );
            if model == 0 {
                prop_assert!(predicted.trace() >= p.trace() * (1.0 - 1e-12), "{} < {}", predicted.trace(), p.trace());
            }
            p = if observe { kf.update_cov(&predicted, r2) } else { predicted };
        }
    }

    #[test]
    fn ci_trace_never_exceeds_the_smallest_input(inputs in prop::collection::vec(estimate(), 1..5)) {
        let fused = covariance_intersection(&inputs);
        let smallest = inputs.iter().map(|e| e.cov.trace()).fold(f64::INFINITY, f64::min);
        prop_assert!(fused.cov.trace() <= smallest * (1.0 + 1e-9), "{} > {}", fused.cov.trace(), smallest);
        prop_assert!(is_spd(&fused.cov));
    }

    #[test]
    fn no_lattice_sequence_beats_exhaustive(problem in small_problem()) {
        let mut ex = Exhaustive::new(LatticeSettings::default());
        let plan = ex.plan(&problem, &Budget::unlimited()).unwrap();
        let ev = problem.evaluator().unwrap();
        let lattice = Lattice::new(3, &problem.uav);
        // Brute force over all 27² sequences with the evaluator alone.
        let mut best = f64::INFINITY;
        for a in &lattice.controls {
            for b in &lattice.controls {
                let e = ev.evaluate(&[*a, *b]);
                if e.feasible {
                    best = best.min(e.objective);
                }
            }
        }
        if best.is_finite() {
            prop_assert_eq!(plan.status, PlanStatus::Optimal);
            let j = ev.evaluate(&plan.controls);
            prop_assert!(j.feasible);
            prop_assert!((j.objective - best).abs() <= 1e-12 * best.abs(), "exhaustive {} vs brute force {}", j.objective, best);
        } else {
            prop_assert_eq!(plan.status, PlanStatus::Infeasible);
        }
    }
}

/// Random small problems with K = 2: agent state within the limits, 1–3 targets
/// near it, 0–2 other agents close enough to matter.
fn small_problem() -> impl Strategy<Value = Problem> {
    let state = (
        -5.0f64..5.0,
        -5.0f64..5.0,
        25.0f64..60.0,
        -6.0f64..6.0,
        -6.0f64..6.0,
        -3.0f64..3.0,
    );
    let target = (
        -15.0f64..15.0,
        -15.0f64..15.0,
        -1.0f64..1.0,
        -1.0f64..1.0,
        spd(),
    );
    let other = (-8.0f64..8.0, -8.0f64..8.0, 25.0f64..60.0);
    (
        state,
        prop::collection::vec(target, 1..4),
        prop::collection::vec(other, 0..3),
    )
        .prop_map(|(s, ts, os)| Problem {
            agent: 0,
            step: 0,
            horizon: 2,
            uav: UavModel::new(&UavConfig::default(), 1.0),
            sensor: Sensor::new(&CameraConfig::default(), &DetectionConfig::default()),
            kalman: KalmanModel::new(1.0, 1.0),
            noise_scale: 1.0,
            collision_distance: 2.5,
            state: [s.0, s.1, s.2, s.3, s.4, s.5],
            targets: ts
                .into_iter()
                .enumerate()
                .map(|(j, (x, y, vx, vy, cov))| TargetPrior {
                    target: j,
                    drift: None,
                    mean: [x, y, vx, vy],
                    cov: std::array::from_fn(|r| std::array::from_fn(|c| cov[(r, c)])),
                })
                .collect(),
            others: os
                .into_iter()
                .enumerate()
                .map(|(i, (x, y, z))| OtherPlan {
                    agent: i + 1,
                    positions: vec![[x, y, z], [x, y, z]],
                })
                .collect(),
            warm_start: None,
            visibility: castaway::problem::Visibility::Mean,
            objective: castaway::problem::Objective::Known,
            clutter_density: 0.0,
            gate_probability: castaway::problem::DEFAULT_GATE_PROBABILITY,
        })
}
