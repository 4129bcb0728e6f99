//! Every exact backend against the stored optimum of every library instance
//! (`scenarios/instances/`, whose optima come from exhaustive enumeration of the
//! 3-level lattice, MODEL.md §8).
//!
//! ONE loop over the exact backends: add a new exact backend to [`EXACT`]
//! (see "Adding a backend" in `src/planners/mod.rs`). Every backend must claim
//! `optimal`, return a plan the evaluator accepts, and reach the stored J within
//! `1e-9·|J|` on every instance with a stored exhaustive optimum (all K = 3
//! instances, and the K = 5 ones, whose optima are also exhaustive), and return
//! exactly the stored plan: the problem orders ties, so the optimum is unique. The
//! deterministic node counts of `exhaustive` are checked against the stored ones.

use std::path::Path;

use castaway::instances::{load_dir, Instance};
use castaway::planners::{Budget, PlanStatus, SolverConfig};
use castaway::problem::objectives_agree;

/// The exact lattice backends, by built-in solver name.
const EXACT: &[&str] = &["exhaustive", "bnb"];

/// Relative tolerance of "equals the stored optimum".
const TOL: f64 = 1e-9;

fn library() -> Vec<Instance> {
    library_in("scenarios/instances")
}

fn library_in(folder: &str) -> Vec<Instance> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(folder);
    load_dir(&dir).unwrap_or_else(|e| panic!("library does not load: {e}"))
}

#[test]
fn every_exact_backend_reaches_the_stored_optimum() {
    let failures = exact_failures(&library(), 50);
    assert!(
        failures.is_empty(),
        "{} failure(s):\n{}",
        failures.len(),
        failures[..failures.len().min(20)].join("\n")
    );
}

/// The frozen drift-aware problems (`scenarios/instances-drift-aware/`:
/// `estimator.motion = "drift-aware"`, both residuals, perfect and perturbed
/// forecasts): every problem carries its drift displacements, and every exact
/// backend returns exhaustive's stored plan on each.
#[test]
fn every_exact_backend_reaches_the_stored_optimum_of_drift_aware_problems() {
    let lib = library_in("scenarios/instances-drift-aware");
    assert!(lib.len() >= 30, "{}", lib.len());
    assert!(lib
        .iter()
        .all(|i| !i.problem.targets.is_empty()
            && i.problem.targets.iter().all(|t| t.drift.is_some())));
    let failures = exact_failures(&lib, 20);
    assert!(
        failures.is_empty(),
        "{} failure(s):\n{}",
        failures.len(),
        failures[..failures.len().min(20)].join("\n")
    );
}

/// The frozen clutter problems (`scenarios/instances-clutter/`: anonymous
/// detections, `clutter_density = 1e-3`, `planning.objective = "irf"`, both
/// visibilities, C = 3–5, N = 2–3, K = 3 and 5): the objective's
/// pseudo-updates are scaled by `q₂`, and bnb's bound with it must stay
/// admissible: every exact backend returns exhaustive's stored plan on each.
#[test]
fn every_exact_backend_reaches_the_stored_optimum_of_clutter_problems() {
    use castaway::problem::{Objective, Visibility};
    let lib = library_in("scenarios/instances-clutter");
    assert!(lib.len() >= 24, "{}", lib.len());
    assert!(lib.iter().all(|i| i.problem.objective == Objective::Irf
        && i.problem.clutter_density == 1e-3
        && (3..=5).contains(&i.problem.targets.len())));
    for vis in [Visibility::Mean, Visibility::Expected] {
        assert!(lib.iter().any(|i| i.problem.visibility == vis), "{vis:?}");
    }
    let failures = exact_failures(&lib, 16);
    assert!(
        failures.is_empty(),
        "{} failure(s):\n{}",
        failures.len(),
        failures[..failures.len().min(20)].join("\n")
    );
}

/// Every exact backend on every instance of `lib` with a stored exhaustive
/// optimum (at least `min_k3` of them at K = 3): what went wrong.
fn exact_failures(lib: &[Instance], min_k3: usize) -> Vec<String> {
    let with_optimum: Vec<&Instance> = lib
        .iter()
        .filter(|i| i.optimum.as_ref().is_some_and(|o| o.solver == "exhaustive"))
        .collect();
    let k3 = with_optimum
        .iter()
        .filter(|i| i.problem.horizon == 3)
        .count();
    assert!(
        k3 >= min_k3,
        "only {k3} K = 3 instances with a stored optimum"
    );
    let mut failures = Vec::new();
    for name in EXACT {
        let cfg = SolverConfig::resolve(name, Path::new("no-such-folder"))
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        for inst in &with_optimum {
            let opt = inst
                .optimum
                .as_ref()
                .map(|o| o.objective)
                .unwrap_or(f64::NAN);
            let mut planner = match cfg.build() {
                Ok(p) => p,
                Err(e) => {
                    failures.push(format!("{name}: cannot build: {e}"));
                    break;
                }
            };
            let ev = inst.problem.evaluator().unwrap();
            match planner.plan(&inst.problem, &Budget::unlimited()) {
                Err(e) => failures.push(format!("{name} on {}: error: {e}", inst.id)),
                Ok(plan) => {
                    let e = ev.evaluate(&plan.controls);
                    if plan.status != PlanStatus::Optimal {
                        failures.push(format!(
                            "{name} on {}: status {}",
                            inst.id,
                            plan.status.as_str()
                        ));
                    } else if !e.feasible {
                        failures.push(format!("{name} on {}: infeasible plan", inst.id));
                    } else if !objectives_agree(e.objective, opt, TOL) {
                        failures.push(format!(
                            "{name} on {}: J = {} but the stored optimum is {opt}",
                            inst.id, e.objective
                        ));
                    } else if inst.optimum.as_ref().map(|o| &o.controls) != Some(&plan.controls) {
                        // The problem's order breaks every tie (J, then pursuit,
                        // then lattice order with a coasting last control), so
                        // an exact backend returns the very plan stored.
                        failures.push(format!(
                            "{name} on {}: J agrees but the plan {:?} is not the stored {:?}",
                            inst.id,
                            plan.controls,
                            inst.optimum.as_ref().map(|o| &o.controls)
                        ));
                    }
                    if *name == "exhaustive" {
                        let stored = inst.optimum.as_ref().map(|o| o.nodes);
                        if Some(plan.stats.nodes) != stored {
                            failures.push(format!(
                                "exhaustive on {}: {} nodes, stored {stored:?}",
                                inst.id, plan.stats.nodes
                            ));
                        }
                    }
                }
            }
        }
    }
    failures
}

/// `bnb` with `expected` visibility (its own admissible bound) returns
/// `exhaustive`'s very plan on every library problem switched to `expected`.
#[test]
fn bnb_is_exhaustive_with_expected_visibility() {
    use castaway::problem::Visibility;
    let lib = library();
    let mut failures = Vec::new();
    let mut compared = 0;
    for inst in &lib {
        let mut problem = inst.problem.clone();
        if problem.visibility == Visibility::Expected || problem.horizon > 3 {
            // Stored `expected` instances are covered by the test above; K = 5
            // exhaustive runs are too slow to repeat here.
            continue;
        }
        problem.visibility = Visibility::Expected;
        let mut plans = Vec::new();
        for name in EXACT {
            let cfg = SolverConfig::resolve(name, Path::new("no-such-folder")).unwrap();
            let plan = cfg
                .build()
                .unwrap()
                .plan(&problem, &Budget::unlimited())
                .unwrap();
            plans.push(plan);
        }
        compared += 1;
        let ev = problem.evaluator().unwrap();
        let (a, b) = (&plans[0], &plans[1]);
        if a.status != PlanStatus::Optimal || b.status != PlanStatus::Optimal {
            failures.push(format!(
                "{}: statuses {:?} {:?}",
                inst.id, a.status, b.status
            ));
        } else if a.controls != b.controls {
            failures.push(format!(
                "{}: exhaustive J = {} {:?}, bnb J = {} {:?}",
                inst.id,
                ev.evaluate(&a.controls).objective,
                a.controls,
                ev.evaluate(&b.controls).objective,
                b.controls
            ));
        }
    }
    assert!(compared >= 50, "only {compared} instances compared");
    assert!(
        failures.is_empty(),
        "{} failure(s):\n{}",
        failures.len(),
        failures[..failures.len().min(20)].join("\n")
    );
}

/// `bnb` with the `irf` objective returns `exhaustive`'s very plan on every
/// K = 3 library problem switched to `irf` at a dense clutter (10⁻² per m²,
/// ten times the frozen clutter instances', so `q₂` is well below `P_D·P_G`),
/// with each problem's own visibility.
#[test]
fn bnb_is_exhaustive_with_the_irf_objective_on_the_library() {
    use castaway::problem::Objective;
    let mut failures = Vec::new();
    let mut compared = 0;
    for inst in library().iter().filter(|i| i.problem.horizon == 3) {
        let mut problem = inst.problem.clone();
        problem.objective = Objective::Irf;
        problem.clutter_density = 1e-2;
        let plans: Vec<_> = EXACT
            .iter()
            .map(|name| {
                let cfg = SolverConfig::resolve(name, Path::new("no-such-folder")).unwrap();
                cfg.build()
                    .unwrap()
                    .plan(&problem, &Budget::unlimited())
                    .unwrap()
            })
            .collect();
        compared += 1;
        let (a, b) = (&plans[0], &plans[1]);
        if a.status != b.status || a.controls != b.controls || a.objective != b.objective {
            failures.push(format!(
                "{}: exhaustive {:?} J = {:?} {:?}, bnb {:?} J = {:?} {:?}",
                inst.id, a.status, a.objective, a.controls, b.status, b.objective, b.controls
            ));
        }
    }
    assert!(compared >= 50, "only {compared} instances compared");
    assert!(
        failures.is_empty(),
        "{} failure(s):\n{}",
        failures.len(),
        failures[..failures.len().min(20)].join("\n")
    );
}

/// The 5-level lattice (`solvers/bnb-5.toml`): `bnb` returns the plan of
/// `exhaustive` at 5 levels on the K = 3 library problems, and it is at or below
/// the stored 3-level optimum (the 5-level lattice holds the 3-level one).
#[test]
fn bnb_5_is_exhaustive_on_the_5_level_lattice() {
    use castaway::planners::exhaustive::Exhaustive;
    use castaway::planners::lattice::LatticeSettings;
    use castaway::planners::{Backend, Planner};
    let cfg = SolverConfig::resolve("bnb-5", Path::new("no-such-folder")).unwrap();
    let Backend::Bnb(s) = &cfg.backend else {
        panic!("bnb-5 is not a bnb configuration");
    };
    assert_eq!(s.levels, 5);
    let mut checked = 0;
    let mut below = 0;
    for inst in library().iter().filter(|i| i.problem.horizon == 3) {
        let three = inst.optimum.as_ref().map(|o| o.objective);
        let ex = Exhaustive::new(LatticeSettings { levels: 5 })
            .plan(&inst.problem, &Budget::unlimited())
            .unwrap();
        let plan = cfg
            .build()
            .unwrap()
            .plan(&inst.problem, &Budget::unlimited())
            .unwrap();
        assert_eq!(plan.status, ex.status, "{}", inst.id);
        assert_eq!(plan.controls, ex.controls, "{}", inst.id);
        if let (Some(j5), Some(j3)) = (plan.objective, three) {
            assert!(j5 <= j3 * (1.0 + TOL), "{}: {j5} > 3-level {j3}", inst.id);
            below += usize::from(j5 < j3 * (1.0 - TOL));
        }
        checked += 1;
    }
    assert!(checked >= 100, "{checked}");
    assert!(below > 0, "the 5-level lattice never beat the 3-level one");
}
