//! Work budgets (`max_evaluations`, `planners::Budget`): every lattice backend
//! stops at its budget with a verified incumbent and status `time_limit`, the
//! cut plan is a deterministic function of the budget, and the depth-first
//! exact backends are anytime (a larger budget never returns a worse plan).

use std::path::Path;

use castaway::instances::{load_dir, Instance};
use castaway::planners::{Budget, Plan, PlanStatus, SolverConfig};

fn library(horizon: usize) -> Vec<Instance> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/instances");
    let lib = load_dir(&dir).unwrap_or_else(|e| panic!("library does not load: {e}"));
    lib.into_iter()
        .filter(|i| i.problem.horizon == horizon)
        .step_by(5)
        .collect()
}

fn solve(name: &str, inst: &Instance, max: Option<u64>) -> Plan {
    let cfg = SolverConfig::resolve(name, Path::new("no-such-folder")).unwrap();
    let mut planner = cfg.build().unwrap();
    planner.set_seed(castaway::solve::instance_planner_seed(inst));
    planner
        .plan(
            &inst.problem,
            &Budget::unlimited().with_max_evaluations(max),
        )
        .unwrap()
}

#[test]
fn every_lattice_backend_honours_the_work_budget() {
    let lib = library(3);
    assert!(lib.len() >= 20, "{}", lib.len());
    for name in ["exhaustive", "bnb", "greedy", "mcts"] {
        for inst in &lib {
            let opt = inst.optimum.as_ref().unwrap().objective;
            let ev = inst.problem.evaluator().unwrap();
            let full = solve(name, inst, None);
            for max in [1u64, 7, 30, 100] {
                let plan = solve(name, inst, Some(max));
                let again = solve(name, inst, Some(max));
                assert_eq!(plan, again, "{name} {} at {max}", inst.id);
                // A backend stops at the first check past its budget: the
                // step in progress may add two (bnb scores a child, then bounds it).
                assert!(
                    plan.stats.evaluations <= max + 2,
                    "{name} {} spent {} of {max}",
                    inst.id,
                    plan.stats.evaluations
                );
                if full.stats.evaluations > max + 2 {
                    assert_eq!(plan.status, PlanStatus::TimeLimit, "{name} {}", inst.id);
                }
                if let Some(j) = plan.objective {
                    let e = ev.evaluate(&plan.controls);
                    assert!(e.feasible, "{name} {} at {max}", inst.id);
                    assert_eq!(e.objective, j, "{name} {} at {max}", inst.id);
                    assert!(
                        j >= opt * (1.0 - 1e-9),
                        "{name} {} beat the optimum",
                        inst.id
                    );
                }
            }
        }
    }
}

#[test]
fn exact_backends_are_anytime_and_unchanged_at_their_full_budget() {
    for inst in library(3).iter().chain(library(5).iter().take(6)) {
        for name in ["exhaustive", "bnb"] {
            let name = if inst.problem.horizon == 5 && name == "bnb" {
                "bnb-k5"
            } else {
                name
            };
            if inst.problem.horizon == 5 && name == "exhaustive" {
                continue;
            }
            let full = solve(name, inst, None);
            assert_eq!(full.status, PlanStatus::Optimal);
            // Its own work (and the two evaluations a check may come late by):
            // the same plan, still optimal.
            let at = solve(name, inst, Some(full.stats.evaluations + 2));
            assert_eq!(at.status, PlanStatus::Optimal, "{name} {}", inst.id);
            assert_eq!(at.controls, full.controls, "{name} {}", inst.id);
            // A larger budget never returns a worse plan: the depth-first
            // search up to the cut is the same search.
            let mut last = f64::INFINITY;
            for share in [0.05, 0.1, 0.25, 0.5, 0.9] {
                let max = ((full.stats.evaluations as f64 * share).ceil() as u64).max(1);
                let plan = solve(name, inst, Some(max));
                let j = plan.objective.unwrap_or(f64::INFINITY);
                assert!(j <= last, "{name} {}: {j} after {last} at {max}", inst.id);
                last = j;
            }
            assert!(last >= full.objective.unwrap());
        }
    }
}

#[test]
fn mcts_with_the_default_iterations_reaches_the_optimum() {
    for k in [3, 5] {
        let lib = library(k);
        let hits = lib
            .iter()
            .filter(|inst| {
                let opt = inst.optimum.as_ref().unwrap().objective;
                let plan = solve("mcts", inst, None);
                // Scored by the evaluator, not by the backend's own claim.
                let e = inst.problem.evaluator().unwrap().evaluate(&plan.controls);
                e.feasible && (e.objective - opt).abs() <= 1e-9 * opt.abs()
            })
            .count();
        // The bar: at least 90 % of the library at an unlimited budget.
        assert!(
            hits * 10 >= lib.len() * 9,
            "K = {k}: {hits} of {}",
            lib.len()
        );
    }
}

#[test]
fn a_work_budget_outside_its_range_is_refused_naming_the_field() {
    for bad in ["0", "-3", "1000000000001"] {
        let text = format!("name = \"x\"\nmax_evaluations = {bad}\n[backend.bnb]\n");
        let err = SolverConfig::from_toml_str(&text, "x.toml").unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("max_evaluations") && msg.contains("x.toml"),
            "{msg}"
        );
    }
    let ok = SolverConfig::from_toml_str(
        "name = \"x\"\nmax_evaluations = 500\n[backend.mcts]\n",
        "x.toml",
    )
    .unwrap();
    assert_eq!(ok.work_limit(), Some(500));
}
