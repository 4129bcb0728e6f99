//! The `milp-*` backends on varied problems (MODEL.md §7), scored by the one
//! evaluator and checked by an independent simulation of the plan; each
//! solver's optimality claim is checked on the surrogate against other
//! MILP-feasible assignments, and its plans must not change when it is called
//! from several threads at once. CBC and HiGHS run under `--features cbc` /
//! `highs`.
//!
//! Run with `--nocapture` to see the per-backend figures (solve times are
//! printed for information only; nothing here asserts on time).

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use castaway::estimate::kalman::KalmanModel;
use castaway::model::camera::Sensor;
use castaway::model::uav::{Control, UavModel};
use castaway::planners::exhaustive::Exhaustive;
use castaway::planners::lattice::LatticeSettings;
use castaway::planners::milp::{Milp, MilpModel, MilpSettings, MilpSolver};
use castaway::planners::{Budget, PlanError, PlanStatus, Planner};
use castaway::problem::{OtherPlan, Problem, TargetPrior};
use castaway::scenario::{CameraConfig, DetectionConfig, UavConfig};

/// Number of generated problems.
const N_PROBLEMS: u64 = 16;
/// Relative slack on objective comparisons with a solver's claims: solvers
/// accept binaries within ~1e-6 of an integer, which moves the surrogate
/// recomputed from the returned values by ~1e-6 of the Δ terms.
const CLAIM_TOL: f64 = 1e-5;

/// A varied problem from a seed: 1–4 targets around the agent, 0–3 other agents
/// (9, a dense 10-agent fleet, for every fifth seed; some close enough to make
/// the separation constraints bite, some already too close at step 1), random
/// altitude, velocity and covariances; horizon 3 except for a K = 2 and a K = 4
/// instance.
fn problem(seed: u64) -> Problem {
    let mut rng = ChaCha8Rng::seed_from_u64(0x6d69_6c70 ^ seed);
    let uav = UavModel::new(&UavConfig::default(), 1.0);
    let horizon = match seed {
        3 => 2,
        7 => 4,
        _ => 3,
    };
    let z0 = rng.random_range(25.0..60.0);
    let state = [
        rng.random_range(-5.0..5.0),
        rng.random_range(-5.0..5.0),
        z0,
        rng.random_range(-6.0..6.0),
        rng.random_range(-6.0..6.0),
        rng.random_range(-2.0..2.0),
    ];
    let n_targets = 1 + (seed % 4) as usize;
    let spread = if seed.is_multiple_of(3) { 30.0 } else { 15.0 };
    let targets = (0..n_targets)
        .map(|t| {
            let mut cov = [[0.0; 4]; 4];
            let pos_var: f64 = rng.random_range(0.3..6.0);
            let vel_var: f64 = rng.random_range(0.1..1.5);
            for (i, row) in cov.iter_mut().enumerate() {
                row[i] = if i < 2 { pos_var } else { vel_var };
            }
            cov[0][2] = 0.3 * (pos_var * vel_var).sqrt();
            cov[2][0] = cov[0][2];
            TargetPrior {
                target: t,
                drift: None,
                mean: [
                    rng.random_range(-spread..spread),
                    rng.random_range(-spread..spread),
                    rng.random_range(-0.5..0.5),
                    rng.random_range(-0.5..0.5),
                ],
                cov,
            }
        })
        .collect();
    let n_others = if seed % 5 == 4 {
        9
    } else {
        (seed % 4) as usize
    };
    let others = (0..n_others)
        .map(|i| {
            // Start near the agent's predicted path, drift slowly.
            let near = rng.random_range(0.0..1.0) < 0.6;
            let base = if near {
                [
                    state[0] + state[3] * 2.0 + rng.random_range(-3.0..3.0),
                    state[1] + state[4] * 2.0 + rng.random_range(-3.0..3.0),
                    z0 + rng.random_range(-3.0..3.0),
                ]
            } else {
                [
                    rng.random_range(-20.0..20.0),
                    rng.random_range(-20.0..20.0),
                    rng.random_range(25.0..50.0),
                ]
            };
            let vel = [
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(-0.5..0.5),
            ];
            OtherPlan {
                agent: i + 1,
                positions: (1..=horizon)
                    .map(|k| {
                        let k = k as f64;
                        [
                            base[0] + vel[0] * k,
                            base[1] + vel[1] * k,
                            (base[2] + vel[2] * k).max(25.0),
                        ]
                    })
                    .collect(),
            }
        })
        .collect();
    Problem {
        agent: 0,
        step: seed as usize,
        horizon,
        uav,
        sensor: Sensor::new(&CameraConfig::default(), &DetectionConfig::default()),
        kalman: KalmanModel::new(1.0, 1.0),
        noise_scale: 1.0,
        collision_distance: 2.5,
        state,
        targets,
        others,
        warm_start: None,
        visibility: castaway::problem::Visibility::Mean,
        objective: castaway::problem::Objective::Known,
        clutter_density: 0.0,
        gate_probability: castaway::problem::DEFAULT_GATE_PROBABILITY,
    }
}

/// An independent check of a plan: its own integration of x' = Ax + Bu
/// (MODEL.md §3) and its own tests of every limit of MODEL.md §3 and §7.
fn independent_check(p: &Problem, controls: &[Control]) -> Result<(), String> {
    let u = &p.uav;
    let tol = 1e-9;
    if controls.len() != p.horizon {
        return Err(format!(
            "{} controls for horizon {}",
            controls.len(),
            p.horizon
        ));
    }
    let (mut pos, mut vel) = (
        [p.state[0], p.state[1], p.state[2]],
        [p.state[3], p.state[4], p.state[5]],
    );
    for (k, c) in controls.iter().enumerate() {
        for (a, ca) in c.iter().enumerate() {
            // NaN fails too.
            if ca.is_nan() || ca.abs() / u.mass > u.max_accel + tol {
                return Err(format!("control {k} axis {a}: {ca}"));
            }
        }
        for a in 0..3 {
            pos[a] += u.dt * vel[a];
            vel[a] = u.drag * vel[a] + u.dt / u.mass * c[a];
        }
        let step = k + 1;
        if vel[0].abs() > u.max_speed_xy + tol || vel[1].abs() > u.max_speed_xy + tol {
            return Err(format!("step {step}: horizontal speed {vel:?}"));
        }
        if vel[2].abs() > u.max_speed_z + tol {
            return Err(format!("step {step}: vertical speed {}", vel[2]));
        }
        if pos[2] < u.min_altitude - tol || pos[2] > u.max_altitude + tol {
            return Err(format!("step {step}: altitude {}", pos[2]));
        }
        for o in &p.others {
            let q = o.positions[k];
            let d = ((pos[0] - q[0]).powi(2) + (pos[1] - q[1]).powi(2) + (pos[2] - q[2]).powi(2))
                .sqrt();
            if d < p.collision_distance - 1e-6 {
                return Err(format!("step {step}: {d} m from agent {}", o.agent));
            }
        }
    }
    Ok(())
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

struct Summary {
    feasible: usize,
    ratios: Vec<f64>,
    times_ms: Vec<f64>,
    wrong_claims: usize,
    /// Problems where the lattice has a feasible plan and the MILP none.
    missed: usize,
    /// Optimality claims checked against another MILP-feasible assignment.
    surrogate_checks: usize,
}

/// Runs one backend on every problem and checks what can be checked robustly.
fn run_backend(solver: MilpSolver) -> Summary {
    run_settings(MilpSettings {
        solver,
        ..MilpSettings::default()
    })
}

fn run_settings(settings: MilpSettings) -> Summary {
    run_seeds(settings, 0..N_PROBLEMS, true)
}

fn run_seeds(settings: MilpSettings, seeds: std::ops::Range<u64>, verbose: bool) -> Summary {
    let n = seeds.end - seeds.start;
    let solver = settings.solver;
    let mut milp = Milp::new(settings.clone());
    let mut exhaustive = Exhaustive::new(LatticeSettings::default());
    let mut s = Summary {
        feasible: 0,
        ratios: Vec::new(),
        times_ms: Vec::new(),
        wrong_claims: 0,
        missed: 0,
        surrogate_checks: 0,
    };
    for seed in seeds {
        let p = problem(seed);
        let ev = p.evaluator().unwrap();
        let t0 = Instant::now();
        let plan = match milp.plan(&p, &Budget::unlimited()) {
            Ok(plan) => plan,
            Err(e) => panic!("{solver:?} seed {seed}: {e}"),
        };
        s.times_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        assert_eq!(plan.stats.evaluations, 1, "one MILP solve per plan");
        let e = ev.evaluate(&plan.controls);
        // The planner reports the evaluator's J of the controls it returns.
        assert_eq!(plan.objective, Some(e.objective), "seed {seed}");
        assert!(e.objective.is_finite(), "seed {seed}");
        let own = independent_check(&p, &plan.controls);
        assert_eq!(
            e.feasible,
            own.is_ok(),
            "{solver:?} seed {seed}: evaluator {:?} vs independent check {own:?}",
            e.violation
        );
        let ex = exhaustive.plan(&p, &Budget::unlimited()).unwrap();
        if e.feasible {
            s.feasible += 1;
        } else if plan.status == PlanStatus::Optimal {
            s.wrong_claims += 1;
        }
        if !e.feasible && ex.objective.is_some() {
            s.missed += 1;
            println!(
                "  seed {seed}: milp {:?} {:?}, lattice feasible J {:?}",
                plan.status, e.violation, ex.objective
            );
        }
        if plan.status == PlanStatus::Optimal {
            // The solver's claim is checkable on the surrogate: the optimum is no
            // worse than the surrogate of any MILP-feasible assignment, e.g. the
            // one implied by the lattice optimum and by hovering.
            let model = MilpModel::new(&ev, &settings);
            let surrogate = plan.stats.surrogate_objective.unwrap();
            let mut candidates = vec![vec![[0.0; 3]; p.horizon]];
            if ex.status == PlanStatus::Optimal {
                candidates.push(ex.controls.clone());
            }
            for c in candidates {
                let x = model.assignment(&c);
                if model.max_violation(&x) <= 1e-12 {
                    s.surrogate_checks += 1;
                    let other = model.objective_value(&x);
                    assert!(
                        surrogate <= other + CLAIM_TOL * other.abs().max(1.0),
                        "{solver:?} seed {seed}: claimed optimum {surrogate} > {other}"
                    );
                }
            }
            if let Some(b) = plan.stats.bound {
                assert!(
                    b <= surrogate + CLAIM_TOL * surrogate.abs().max(1.0),
                    "{solver:?} seed {seed}: bound {b} above the claimed optimum {surrogate}"
                );
            }
        }
        if let (true, Some(jx)) = (e.feasible, ex.objective) {
            s.ratios.push(e.objective / jx);
        }
        if verbose {
            println!(
            "{solver:?} seed {seed:2} K={} C={} N={}: {:?} J={:.4} exhaustive={:.4} surrogate={:.4} nodes={} {:.1} ms",
            p.horizon,
            p.targets.len(),
            p.others.len(),
            plan.status,
            e.objective,
            ex.objective.unwrap_or(f64::NAN),
            plan.stats.surrogate_objective.unwrap_or(f64::NAN),
            plan.stats.nodes,
            s.times_ms.last().unwrap()
        );
        }
    }
    let mut r = s.ratios.clone();
    let mut t = s.times_ms.clone();
    println!(
        "{solver:?}: feasible {}/{n}, J/J_exhaustive median {:.4} max {:.4} min {:.4}, median solve {:.2} ms, wrong optimal claims {}, missed {}, claim checks {}",
        s.feasible,
        median(&mut r),
        r.iter().copied().fold(f64::NAN, f64::max),
        r.iter().copied().fold(f64::NAN, f64::min),
        median(&mut t),
        s.wrong_claims,
        s.missed,
        s.surrogate_checks
    );
    s
}

fn check_summary(solver: MilpSolver, s: &Summary) {
    // At least 80 % of the plans are feasible.
    assert!(
        s.feasible * 5 >= N_PROBLEMS as usize * 4,
        "{solver:?}: only {}/{N_PROBLEMS} feasible",
        s.feasible
    );
    // The optimality claims were really checked (hover and the lattice optimum
    // are MILP-feasible on most problems).
    assert!(
        s.surrogate_checks >= N_PROBLEMS as usize,
        "{solver:?}: {} claim checks",
        s.surrogate_checks
    );
    assert_eq!(
        s.missed, 0,
        "{solver:?}: infeasible where the lattice is feasible"
    );
    assert_eq!(
        s.wrong_claims, 0,
        "{solver:?}: optimal claims on infeasible plans"
    );
    // J against the lattice optimum. A continuous plan may beat the lattice, and
    // the MILP optimises a linearised surrogate, so neither J ≤ J_lattice nor
    // J ≥ J_lattice holds in general; the robust statement is that the
    // surrogate optimum is not far from the lattice one on typical problems:
    // the median ratio stays within 10 % and no plan is worse by a factor 2.
    let mut r = s.ratios.clone();
    assert!(
        median(&mut r) <= 1.10,
        "{solver:?}: median ratio {}",
        median(&mut r)
    );
    assert!(r.iter().all(|&x| x <= 2.0), "{solver:?}: ratios {r:?}");
}

#[test]
fn milp_microlp_plans_are_feasible_and_near_the_lattice_optimum() {
    let s = run_backend(MilpSolver::Microlp);
    check_summary(MilpSolver::Microlp, &s);
}

#[cfg(feature = "cbc")]
#[test]
fn milp_cbc_plans_are_feasible_and_near_the_lattice_optimum() {
    let s = run_backend(MilpSolver::Cbc);
    check_summary(MilpSolver::Cbc, &s);
}

#[cfg(feature = "highs")]
#[test]
fn milp_highs_plans_are_feasible_and_near_the_lattice_optimum() {
    let s = run_backend(MilpSolver::Highs);
    check_summary(MilpSolver::Highs, &s);
}

#[test]
fn missing_backends_say_which_feature_to_enable() {
    for (solver, feature, on) in [
        (MilpSolver::Cbc, "cbc", cfg!(feature = "cbc")),
        (MilpSolver::Highs, "highs", cfg!(feature = "highs")),
    ] {
        let s = MilpSettings {
            solver,
            ..MilpSettings::default()
        };
        match castaway::planners::milp::build(&s) {
            Ok(p) => {
                assert!(on, "{feature} is off but the backend built");
                assert_eq!(p.name(), solver.backend_name());
            }
            Err(PlanError::NotCompiled(name, f)) => {
                assert!(!on);
                assert_eq!((name, f), (solver.backend_name(), feature));
            }
            Err(e) => panic!("{e}"),
        }
    }
}
/// Frozen instances on which a solver once claimed optimality for an
/// assignment that breaks the model (see `planners::milp`): every backend must
/// now return a feasible plan there.
fn frozen_regressions(solver: MilpSolver) {
    use castaway::instances::Instance;
    for id in [
        "k3-c04-n08-sparse-t0030-a03",
        "k5-natural-a-c08-n04-t0030-a03",
    ] {
        let path = format!(
            "{}/scenarios/instances/{id}.json",
            env!("CARGO_MANIFEST_DIR")
        );
        let inst = Instance::load(std::path::Path::new(&path)).unwrap();
        let settings = MilpSettings {
            solver,
            ..MilpSettings::default()
        };
        let plan = Milp::new(settings)
            .plan(&inst.problem, &Budget::unlimited())
            .unwrap_or_else(|e| panic!("{solver:?} {id}: {e}"));
        let e = inst.problem.evaluator().unwrap().evaluate(&plan.controls);
        assert!(e.feasible, "{solver:?} {id}: {:?}", e.violation);
        assert_eq!(plan.status, PlanStatus::Optimal, "{solver:?} {id}");
        // Both have a stored lattice optimum, which the MILP plans beat.
        let j_star = inst.optimum.as_ref().unwrap().objective;
        assert!(
            e.objective <= j_star,
            "{solver:?} {id}: {} > {j_star}",
            e.objective
        );
    }
}

#[test]
fn milp_microlp_frozen_regressions() {
    frozen_regressions(MilpSolver::Microlp);
}

#[cfg(feature = "cbc")]
#[test]
fn milp_cbc_frozen_regressions() {
    frozen_regressions(MilpSolver::Cbc);
}

#[cfg(feature = "highs")]
#[test]
fn milp_highs_frozen_regressions() {
    frozen_regressions(MilpSolver::Highs);
}

/// The same plans whether a backend is called from one thread or from several
/// at once (the harness solves instances on a rayon pool). Debian's libCbc is
/// not thread-safe (docs/BUILD-NOTES.md); the backend serialises CBC solves.
fn concurrent_plans_match_sequential(solver: MilpSolver) {
    let settings = MilpSettings {
        solver,
        ..MilpSettings::default()
    };
    let problems: Vec<Problem> = (0..N_PROBLEMS).map(problem).collect();
    let sequential: Vec<Vec<Control>> = problems
        .iter()
        .map(|p| {
            Milp::new(settings.clone())
                .plan(p, &Budget::unlimited())
                .unwrap()
                .controls
        })
        .collect();
    let threads = 4;
    let results: Vec<Vec<Vec<Control>>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let (problems, settings) = (&problems, settings.clone());
                scope.spawn(move || {
                    let mut milp = Milp::new(settings);
                    // Each thread walks the problems in a different order.
                    (0..problems.len())
                        .map(|i| {
                            let i = (i + t * 5) % problems.len();
                            (
                                i,
                                milp.plan(&problems[i], &Budget::unlimited())
                                    .unwrap()
                                    .controls,
                            )
                        })
                        .fold(vec![Vec::new(); problems.len()], |mut acc, (i, c)| {
                            acc[i] = c;
                            acc
                        })
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (t, r) in results.iter().enumerate() {
        for (i, c) in r.iter().enumerate() {
            assert_eq!(c, &sequential[i], "{solver:?}: thread {t}, problem {i}");
        }
    }
}

#[test]
fn milp_microlp_is_thread_safe() {
    concurrent_plans_match_sequential(MilpSolver::Microlp);
}

#[cfg(feature = "cbc")]
#[test]
fn milp_cbc_is_thread_safe() {
    concurrent_plans_match_sequential(MilpSolver::Cbc);
}

#[cfg(feature = "highs")]
#[test]
fn milp_highs_is_thread_safe() {
    concurrent_plans_match_sequential(MilpSolver::Highs);
}

/// A finite time limit and non-zero gaps reach every solver without error; a
/// generous limit changes no plan.
fn limits_and_gaps_are_accepted(solver: MilpSolver) {
    let exact = MilpSettings {
        solver,
        ..MilpSettings::default()
    };
    let gapped = MilpSettings {
        mip_gap_rel: 1e-3,
        mip_gap_abs: if solver == MilpSolver::Microlp {
            0.0
        } else {
            1e-3
        },
        ..exact.clone()
    };
    for seed in 0..N_PROBLEMS {
        let p = problem(seed);
        let unlimited = Milp::new(exact.clone())
            .plan(&p, &Budget::unlimited())
            .unwrap();
        let budget = Budget::from_limit(Some(std::time::Duration::from_secs(60)));
        let limited = Milp::new(exact.clone()).plan(&p, &budget).unwrap();
        assert_eq!(
            limited.controls, unlimited.controls,
            "{solver:?} seed {seed}"
        );
        assert_eq!(limited.status, unlimited.status, "{solver:?} seed {seed}");
        let g = Milp::new(gapped.clone())
            .plan(&p, &Budget::unlimited())
            .unwrap();
        assert!(
            matches!(
                g.status,
                PlanStatus::Optimal | PlanStatus::Heuristic | PlanStatus::Infeasible
            ),
            "{solver:?} seed {seed}: {:?}",
            g.status
        );
    }
}

#[test]
fn milp_microlp_accepts_limits_and_gaps() {
    limits_and_gaps_are_accepted(MilpSolver::Microlp);
}

#[cfg(feature = "cbc")]
#[test]
fn milp_cbc_accepts_limits_and_gaps() {
    limits_and_gaps_are_accepted(MilpSolver::Cbc);
}

#[cfg(feature = "highs")]
#[test]
fn milp_highs_accepts_limits_and_gaps() {
    limits_and_gaps_are_accepted(MilpSolver::Highs);
}

/// The survey behind the figures in the module docs of `planners::milp`:
/// `cargo test --release --all-features --test milp survey -- --ignored --nocapture`.
#[test]
#[ignore = "survey of 200 problems, run by hand"]
fn survey() {
    use castaway::planners::milp::CollisionModel;
    for solver in [MilpSolver::Microlp, MilpSolver::Cbc, MilpSolver::Highs] {
        if !solver.is_compiled() {
            continue;
        }
        for collision in [CollisionModel::Disjunctive, CollisionModel::HalfSpace] {
            println!("=== {collision:?}");
            let settings = MilpSettings {
                solver,
                collision,
                ..MilpSettings::default()
            };
            run_seeds(settings, 0..200, false);
        }
    }
}
