//! The steppable mission (`castaway::sim::Mission`): stepping it is
//! `run_mission`; flying every agent by the configured planner's proposals
//! reproduces it row for row; given controls fly as given (or, when
//! infeasible, the recorded fallback); a proposal made against plans that no
//! longer hold flies as given controls.

use castaway::verdict::{Fallback, VerifiedStatus};
use std::path::Path;

use castaway::metrics::SolveRecord;
use castaway::planners::SolverConfig;
use castaway::scenario::{Dropout, LoadedScenario, Scenario};
use castaway::sim::{
    complete_with_braking, run_mission, Mission, MissionLog, MissionOptions, Pilot, GIVEN_SOLVER,
};

fn showcase(steps: i64) -> LoadedScenario {
    let mut loaded = Scenario::load(Path::new("scenarios/paper-showcase-robust.toml")).unwrap();
    loaded.scenario.time.steps = steps;
    loaded
}

fn bnb() -> SolverConfig {
    SolverConfig::resolve("bnb", Path::new("solvers")).unwrap()
}

fn recording() -> MissionOptions {
    MissionOptions {
        record: true,
        ..Default::default()
    }
}

/// A solve row without its times (they differ between any two solves).
fn untimed(r: &SolveRecord) -> SolveRecord {
    SolveRecord {
        wall_us: 0.0,
        cpu_us: None,
        ..r.clone()
    }
}

fn same_rows(a: &MissionLog, b: &MissionLog) {
    assert_eq!(a.agents, b.agents);
    assert_eq!(a.targets, b.targets);
    assert_eq!(a.measurements, b.measurements);
    assert_eq!(a.plans, b.plans);
    let sa: Vec<SolveRecord> = a.solves.iter().map(untimed).collect();
    let sb: Vec<SolveRecord> = b.solves.iter().map(untimed).collect();
    assert_eq!(sa, sb);
}

#[test]
fn proposals_flown_as_proposals_are_run_mission() {
    let loaded = showcase(80);
    let reference = run_mission(&loaded, &bnb(), recording()).unwrap();
    let mut m = Mission::new(&loaded, &bnb(), &recording()).unwrap();
    let mut adopted = 0;
    while !m.is_done() {
        let mut proposals = m.propose().into_iter();
        m.step_with(|a, problem| {
            let p = proposals.next().expect("one proposal per flying agent");
            assert_eq!((p.agent, &p.problem), (a, problem));
            adopted += 1;
            Pilot::Proposal(Box::new(p))
        });
    }
    assert_eq!(adopted, 80 * 2);
    let out = m.finish();
    same_rows(reference.log.as_ref().unwrap(), out.log.as_ref().unwrap());
    let untimed_metrics = |mut x: castaway::metrics::MissionMetrics| {
        x.solve_time_us = Default::default();
        x.solve_cpu_us = Default::default();
        x.deadline_misses = 0;
        x
    };
    assert_eq!(
        untimed_metrics(reference.metrics),
        untimed_metrics(out.metrics)
    );
}

#[test]
fn the_planners_controls_given_fly_the_same_mission() {
    let loaded = showcase(40);
    let reference = run_mission(&loaded, &bnb(), recording()).unwrap();
    let mut m = Mission::new(&loaded, &bnb(), &recording()).unwrap();
    while !m.is_done() {
        let plans = m.propose();
        m.step_with(|a, _| {
            let p = plans.iter().find(|p| p.agent == a).unwrap();
            Pilot::Controls(p.controls.clone())
        });
    }
    let out = m.finish();
    let (r, l) = (reference.log.unwrap(), out.log.unwrap());
    assert_eq!(r.agents, l.agents);
    assert_eq!(r.targets, l.targets);
    assert_eq!(r.measurements, l.measurements);
    assert!(l.solves.iter().all(|s| s.solver == GIVEN_SOLVER
        && s.status == VerifiedStatus::Heuristic
        && s.fallback == Fallback::None));
}

#[test]
fn infeasible_given_controls_fly_the_fallback_and_say_so() {
    let loaded = showcase(5);
    let mut m = Mission::new(&loaded, &bnb(), &recording()).unwrap();
    // Far beyond the acceleration limit of agent 0; agent 1 plans.
    m.step_with(|a, _| {
        if a == 0 {
            Pilot::Controls(vec![[1e3, 0.0, 0.0]])
        } else {
            Pilot::Planner
        }
    });
    let log = m.log().unwrap();
    let row = log.solves.iter().find(|s| s.agent == 0).unwrap();
    assert_eq!(row.solver, GIVEN_SOLVER);
    assert_eq!(row.status, VerifiedStatus::HeuristicInfeasible);
    assert!(row.fallback.applied());
    let flown = log.agents.iter().find(|r| r.agent == 0).unwrap();
    assert!(flown.ux.unwrap().abs() <= 7.0 + 1e-9);
    let planned = log.solves.iter().find(|s| s.agent == 1).unwrap();
    assert_eq!(planned.solver, "bnb");
}

#[test]
fn a_proposal_against_changed_plans_flies_as_given_controls() {
    let loaded = showcase(3);
    let mut m = Mission::new(&loaded, &bnb(), &recording()).unwrap();
    let proposals = m.propose();
    assert_eq!(proposals.len(), 2);
    let first = proposals[0].agent;
    let state = proposals[0].problem.state;
    let uav = m.models().uav;
    // The first agent brakes instead of its plan, so the second agent's problem
    // (which holds the first one's newest plan) is not the one it was proposed for.
    let brake = complete_with_braking(&uav, &state, &[], proposals[0].controls.len());
    assert_ne!(brake, proposals[0].controls);
    m.step_with(|a, _| {
        if a == first {
            Pilot::Controls(brake.clone())
        } else {
            Pilot::Proposal(Box::new(proposals[1].clone()))
        }
    });
    let rows = &m.log().unwrap().solves;
    assert!(rows.iter().all(|s| s.solver == GIVEN_SOLVER), "{rows:?}");
}

#[test]
fn faults_are_drawn_once_per_step_however_often_it_is_looked_at() {
    let mut loaded = showcase(30);
    loaded.scenario.faults.dropout_probability = 0.05;
    loaded.scenario.faults.dropouts = vec![Dropout { agent: 1, step: 20 }];
    let reference = run_mission(&loaded, &bnb(), recording()).unwrap();
    let mut m = Mission::new(&loaded, &bnb(), &recording()).unwrap();
    while !m.is_done() {
        let a = m.begin_step().cloned();
        assert_eq!(m.begin_step().cloned(), a);
        let _ = m.propose();
        let _ = m.propose();
        m.step();
    }
    assert!(m.begin_step().is_none() && m.propose().is_empty());
    same_rows(
        reference.log.as_ref().unwrap(),
        m.finish().log.as_ref().unwrap(),
    );
}

/// `plans.csv` holds every solve's full plan: evaluated on the solve's own
/// problem (captured at every step), the applied rows give the objective
/// that flew (`objective`, or the fallback's `applied_objective`), the
/// rejected rows the backend's, and the seen rows are the problem's other
/// drones.
#[test]
fn every_solves_full_plan_recomputes_its_objective() {
    use castaway::sim::PlanRow;
    // bnb's plans are accepted; the chaos planner's are rejected at chosen
    // solves (NaN controls, a short plan, a false claim), so the fallback flies.
    let loaded = showcase(60);
    for solver in [
        bnb(),
        SolverConfig::resolve("chaos", Path::new("solvers")).unwrap(),
    ] {
        let out = run_mission(
            &loaded,
            &solver,
            MissionOptions {
                record: true,
                capture_every: Some(1),
                ..Default::default()
            },
        )
        .unwrap();
        let log = out.log.unwrap();
        assert_eq!(out.problems.len(), log.solves.len());
        let mut fallbacks = 0;
        for (problem, solve) in out.problems.iter().zip(&log.solves) {
            assert_eq!((problem.step, problem.agent), (solve.step, solve.agent));
            let rows = |kind: &str| -> Vec<&PlanRow> {
                log.plans
                    .iter()
                    .filter(|r| {
                        r.step == problem.step && r.agent == problem.agent && r.kind == kind
                    })
                    .collect()
            };
            let controls = |rows: &[&PlanRow]| -> Vec<[f64; 3]> {
                rows.iter()
                    .map(|r| [r.ux.unwrap(), r.uy.unwrap(), r.uz.unwrap()])
                    .collect()
            };
            let ev = problem.evaluator().unwrap();
            let applied = rows("applied");
            assert_eq!(applied.len(), problem.horizon);
            let j = ev.evaluate(&controls(&applied)).objective;
            let flown = if solve.fallback == Fallback::None {
                solve.objective
            } else {
                fallbacks += 1;
                solve.applied_objective
            };
            if let Some(flown) = flown {
                assert_eq!(j.to_bits(), flown.to_bits(), "{solve:?}");
            }
            let rejected = rows("rejected");
            if solve.fallback != Fallback::None && !rejected.is_empty() {
                let j = ev.evaluate(&controls(&rejected)).objective;
                if let Some(o) = solve.objective {
                    assert_eq!(j.to_bits(), o.to_bits(), "{solve:?}");
                }
            }
            let seen = rows("seen");
            let expected: usize = problem.others.iter().map(|o| o.positions.len()).sum();
            assert_eq!(seen.len(), expected);
            for (r, (o, p)) in seen.iter().zip(
                problem
                    .others
                    .iter()
                    .flat_map(|o| o.positions.iter().map(move |p| (o, p))),
            ) {
                assert_eq!(
                    (r.other, [r.x, r.y, r.z]),
                    (Some(o.agent), [Some(p[0]), Some(p[1]), Some(p[2])])
                );
            }
        }
        if solver.name == "chaos" {
            assert!(fallbacks > 0, "chaos makes the fallback fly");
        }
    }
}
