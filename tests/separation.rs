//! Whichever planner flies, no two drones come closer than d_t (issue 11): the
//! evaluator rejects a colliding plan, the fallback picks a safe action, and
//! only a step recorded as `no_safe_action` may break the distance.

use std::path::Path;

use castaway::planners::SolverConfig;
use castaway::scenario::Scenario;
use castaway::sim::{run_mission, MissionOptions};
use castaway::verdict::Fallback;
use proptest::prelude::*;

/// Every planner of the project that runs without optional features.
const PLANNERS: &[&str] = &[
    "exhaustive",
    "bnb",
    "greedy",
    "centroid",
    "bnb-continuous",
    "milp-microlp",
];

/// A crowded little mission: drones placed close together near the castaways.
fn scenario(seed: u64, agents: usize, castaways: usize, distance: f64, radius: f64) -> String {
    format!(
        "[time]\nsteps = 6\n[castaways]\ncount = {castaways}\nspread = 4.0\n\
         [fleet]\ncount = {agents}\nplacement_radius = {radius}\naltitude_range = [25.0, 30.0]\n\
         [planning]\ncollision_distance = {distance}\n[seeds]\nmaster = {seed}\n"
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3, ..ProptestConfig::default() })]

    #[test]
    fn flown_separation_never_falls_below_the_collision_distance(
        seed in 0u64..1_000_000,
        agents in 2usize..=3,
        castaways in 1usize..=3,
        distance in 2.0f64..6.0,
        radius in 6.0f64..12.0,
    ) {
        let text = scenario(seed, agents, castaways, distance, radius);
        let loaded = Scenario::from_toml_str(&text, "random.toml")
            .unwrap()
            .prepare("random.toml", Path::new("."))
            .unwrap();
        let solvers = Path::new(env!("CARGO_MANIFEST_DIR")).join("solvers");
        for name in PLANNERS {
            let solver = SolverConfig::resolve(name, &solvers).unwrap();
            let out = run_mission(
                &loaded,
                &solver,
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
