//! Whichever planner flies, no two drones come closer than d_t (issue 11): the
//! evaluator rejects a colliding plan, the fallback picks a safe action, and
//! only a step recorded as `no_safe_action` may break the distance.

use std::path::Path;

use castaway::planners::SolverConfig;
use castaway::scenario::Scenario;
use castaway::sim::{run_mission, MissionOptions};
use castaway::verdict::Fallback;
use proptest::prelude::*;

/// Every solver file of `solvers/` whose backend this build has (`chaos`
/// included: its planted faults must be caught by the fallback like any
/// other failure); only the MILP backends of cargo features that are off
/// are left out.
fn planners() -> Vec<SolverConfig> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("solvers");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    files
        .iter()
        .filter_map(|f| match SolverConfig::resolve(f.to_str().unwrap(), &dir) {
            Ok(cfg) => Some(cfg),
            Err(e) if e.to_string().contains("is not compiled into this build") => None,
            Err(e) => panic!("{}: {e}", f.display()),
        })
        .collect()
}

/// A crowded little mission: drones placed close together near the castaways,
/// each solve within `budget` evaluations when one is given (plans cut by a
/// budget must keep the distance too).
fn scenario(
    seed: u64,
    agents: usize,
    castaways: usize,
    distance: f64,
    radius: f64,
    budget: Option<u64>,
) -> String {
    let budget = budget
        .map(|b| format!("max_evaluations = {b}\n"))
        .unwrap_or_default();
    format!(
        "[time]\nsteps = 12\n[castaways]\ncount = {castaways}\nspread = 4.0\n\
         [fleet]\ncount = {agents}\nplacement_radius = {radius}\naltitude_range = [25.0, 30.0]\n\
         [planning]\ncollision_distance = {distance}\n{budget}[seeds]\nmaster = {seed}\n"
    )
}

/// The work budget of `bnb-continuous` here: uncapped, one solve of a crowded
/// problem may take seconds of LP work (`bnb-continuous-loop`, its closed-loop
/// configuration, caps its nodes); cut, it still flies verified plans only.
const CONTINUOUS_BUDGET: u64 = 300;

proptest! {
    #![proptest_config(ProptestConfig { cases: 8, ..ProptestConfig::default() })]

    #[test]
    fn flown_separation_never_falls_below_the_collision_distance(
        seed in 0u64..1_000_000,
        agents in 2usize..=3,
        castaways in 1usize..=3,
        distance in 2.0f64..6.0,
        radius in 6.0f64..12.0,
        budget in prop::option::of(50u64..5000),
    ) {
        let load = |budget| {
            let text = scenario(seed, agents, castaways, distance, radius, budget);
            Scenario::from_toml_str(&text, "random.toml")
                .unwrap()
                .prepare("random.toml", Path::new("."))
                .unwrap()
        };
        let (loaded, capped) = (load(budget), load(Some(budget.unwrap_or(u64::MAX).min(CONTINUOUS_BUDGET))));
        let all = planners();
        prop_assert!(all.len() >= 12, "{} planners", all.len());
        prop_assert!(all.iter().any(|c| c.name == "mcts") && all.iter().any(|c| c.name == "chaos"));
        for solver in &all {
            let name = &solver.name;
            let out = run_mission(
                if *name == "bnb-continuous" { &capped } else { &loaded },
                solver,
                MissionOptions { record: true, ..MissionOptions::default() },
            )
            .unwrap();
            let log = out.log.as_ref().unwrap();
            let unsafe_steps: Vec<usize> = log
                .solves
                .iter()
                .filter(|r| r.fallback == Fallback::NoSafeAction)
                .map(|r| r.step)
                .collect();
            for (step, d) in out.metrics.separation_per_step.iter().enumerate() {
                // separation_per_step[s] is the separation after s steps flown.
                let excused = step > 0 && unsafe_steps.contains(&(step - 1));
                prop_assert!(
                    *d >= distance - 1e-6 || excused,
                    "{name}: separation {d} < d_t = {distance} after {step} steps (seed {seed}, {agents} drones)"
                );
            }
        }
    }
}
