//! `bnb-continuous` against the evaluator and the exact lattice optimum.
//!
//! The problems are generated from fixed seeds (several targets, other agents
//! nearby, random velocities), so every count below is deterministic.

use std::time::Instant;

use castaway::estimate::kalman::KalmanModel;
use castaway::model::camera::Sensor;
use castaway::model::uav::UavModel;
use castaway::planners::bnb_continuous::{ContinuousBnb, ContinuousBnbSettings};
use castaway::planners::exhaustive::Exhaustive;
use castaway::planners::lattice::LatticeSettings;
use castaway::planners::{Budget, PlanStatus, Planner};
use castaway::problem::{OtherPlan, Problem, TargetPrior};
use castaway::scenario::{CameraConfig, DetectionConfig, UavConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Relative tolerance of "J(bnb-continuous) ≤ J(exhaustive)".
const J_TOL: f64 = 1e-6;

fn base_problem(horizon: usize) -> Problem {
    Problem {
        agent: 0,
        step: 0,
        horizon,
        uav: UavModel::new(&UavConfig::default(), 1.0),
        sensor: Sensor::new(&CameraConfig::default(), &DetectionConfig::default()),
        kalman: KalmanModel::new(1.0, 1.0),
        noise_scale: 1.0,
        collision_distance: 2.5,
        state: [0.0, 0.0, 30.0, 0.0, 0.0, 0.0],
        targets: Vec::new(),
        others: Vec::new(),
        warm_start: None,
        visibility: castaway::problem::Visibility::Mean,
        objective: castaway::problem::Objective::Known,
        clutter_density: 0.0,
        gate_probability: castaway::problem::DEFAULT_GATE_PROBABILITY,
    }
}

/// A random problem: 1–4 targets within about 15 m of the agent, 0–2 other
/// agents flying nearby (at least `min_others`), horizon 3.
fn generated(seed: u64, min_others: usize) -> Problem {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut p = base_problem(3);
    let z0 = rng.random_range(25.0..45.0);
    p.state = [
        rng.random_range(-5.0..5.0),
        rng.random_range(-5.0..5.0),
        z0,
        rng.random_range(-3.0..3.0),
        rng.random_range(-3.0..3.0),
        rng.random_range(-2.0..2.0),
    ];
    let centre = [rng.random_range(-8.0..8.0), rng.random_range(-8.0..8.0)];
    let n_targets = rng.random_range(1..=4);
    for t in 0..n_targets {
        let a: f64 = rng.random_range(0.3..3.0);
        let b = rng.random_range(0.2..1.5);
        let cross = rng.random_range(-0.2..0.2) * (a * b).sqrt();
        p.targets.push(TargetPrior {
            target: t,
            drift: None,
            mean: [
                centre[0] + rng.random_range(-9.0..9.0),
                centre[1] + rng.random_range(-9.0..9.0),
                rng.random_range(-0.6..0.6),
                rng.random_range(-0.6..0.6),
            ],
            cov: [
                [a, 0.0, cross, 0.0],
                [0.0, a, 0.0, cross],
                [cross, 0.0, b, 0.0],
                [0.0, cross, 0.0, b],
            ],
        });
    }
    let p1 = [
        p.state[0] + p.state[3],
        p.state[1] + p.state[4],
        p.state[2] + p.state[5],
    ];
    let n_others = rng.random_range(min_others..=2);
    for i in 0..n_others {
        loop {
            let start = [
                p1[0] + rng.random_range(-8.0..8.0),
                p1[1] + rng.random_range(-8.0..8.0),
                rng.random_range(25.0..50.0),
            ];
            let v = [
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(-1.0..1.0),
            ];
            let d1 = ((start[0] - p1[0]).powi(2)
                + (start[1] - p1[1]).powi(2)
                + (start[2] - p1[2]).powi(2))
            .sqrt();
            if d1 < p.collision_distance + 0.5 {
                continue;
            }
            let positions = (0..3)
                .map(|k| {
                    let t = k as f64;
                    [
                        start[0] + t * v[0],
                        start[1] + t * v[1],
                        (start[2] + t * v[2]).max(25.0),
                    ]
                })
                .collect();
            p.others.push(OtherPlan {
                agent: i + 1,
                positions,
            });
            break;
        }
    }
    p
}

fn bnb() -> ContinuousBnb {
    ContinuousBnb::new(ContinuousBnbSettings::default()).unwrap()
}

#[test]
fn plans_are_feasible_on_varied_problems_with_other_agents() {
    let mut optimal = 0;
    for seed in 0..24 {
        let p = generated(1000 + seed, 1);
        assert!(!p.others.is_empty());
        let ev = p.evaluator().unwrap();
        let plan = bnb().plan(&p, &Budget::unlimited()).unwrap();
        let e = ev.evaluate(&plan.controls);
        assert!(
            e.feasible,
            "seed {seed}: {:?} ({:?})",
            e.violation, plan.status
        );
        assert!(
            matches!(
                plan.status,
                PlanStatus::Optimal | PlanStatus::Heuristic | PlanStatus::TimeLimit
            ),
            "seed {seed}: {:?}",
            plan.status
        );
        assert_eq!(plan.objective, Some(e.objective), "seed {seed}");
        let bound = plan.stats.bound.expect("a bound");
        assert!(bound <= e.objective + 1e-12, "seed {seed}");
        if plan.status == PlanStatus::Optimal {
            optimal += 1;
        }
        // Deterministic work: every explored node is capped.
        assert!(
            plan.stats.nodes >= 1 && plan.stats.nodes <= 5000,
            "seed {seed}"
        );
    }
    assert!(optimal >= 12, "only {optimal}/24 closed their gap");
}

#[test]
fn continuous_plans_match_or_beat_the_lattice_optimum_and_bounds_are_admissible() {
    let n = 20;
    let mut at_most = 0;
    let mut times = Vec::new();
    let mut nodes = Vec::new();
    let mut exceptions = Vec::new();
    for seed in 0..n {
        let p = generated(seed, 0);
        let ev = p.evaluator().unwrap();
        let ex = Exhaustive::new(LatticeSettings::default())
            .plan(&p, &Budget::unlimited())
            .unwrap();
        assert_eq!(ex.status, PlanStatus::Optimal, "seed {seed}");
        let j_lattice = ex.objective.unwrap();
        let t = Instant::now();
        let plan = bnb().plan(&p, &Budget::unlimited()).unwrap();
        times.push(t.elapsed().as_secs_f64() * 1e3);
        nodes.push(plan.stats.nodes);
        let e = ev.evaluate(&plan.controls);
        assert!(e.feasible, "seed {seed}");
        let bound = plan.stats.bound.expect("a bound");
        // Admissibility: the proven bound is below every feasible plan's J.
        assert!(
            bound <= j_lattice * (1.0 + 1e-12),
            "seed {seed}: bound {bound} > lattice optimum {j_lattice}"
        );
        assert!(bound <= e.objective * (1.0 + 1e-12), "seed {seed}");
        if e.objective <= j_lattice * (1.0 + J_TOL) {
            at_most += 1;
        } else {
            exceptions.push((seed, e.objective, j_lattice, plan.status, plan.stats.nodes));
        }
    }
    times.sort_by(f64::total_cmp);
    let mut sorted_nodes = nodes.clone();
    sorted_nodes.sort();
    println!(
        "bnb-continuous on {n} problems: J <= lattice optimum on {at_most}/{n}; median wall {:.2} ms \
         (max {:.2} ms); median nodes {} (max {})",
        times[n as usize / 2],
        times[n as usize - 1],
        sorted_nodes[n as usize / 2],
        sorted_nodes[n as usize - 1]
    );
    for (seed, j, jl, status, nodes) in &exceptions {
        println!("  exception: seed {seed}: J {j} > lattice {jl} ({status:?}, {nodes} nodes)");
    }
    assert!(
        at_most * 10 >= n * 9,
        "J <= lattice optimum on only {at_most}/{n}"
    );
}

#[test]
fn an_unreachable_target_still_gets_a_feasible_plan() {
    let mut p = base_problem(3);
    p.state = [0.0, 0.0, 30.0, 4.0, -2.0, 1.0];
    p.targets.push(TargetPrior {
        target: 0,
        drift: None,
        mean: [800.0, -600.0, 0.0, 0.0],
        cov: [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ],
    });
    p.others.push(OtherPlan {
        agent: 1,
        positions: vec![[4.0, -2.0, 34.0], [8.0, -4.0, 31.0], [12.0, -6.0, 31.0]],
    });
    let ev = p.evaluator().unwrap();
    let plan = bnb().plan(&p, &Budget::unlimited()).unwrap();
    let e = ev.evaluate(&plan.controls);
    assert!(e.feasible, "{:?}", e.violation);
    assert_eq!(e.observations, 0);
    // Nothing can be observed, so J is the prediction-only cost and the bound is exact.
    assert_eq!(plan.status, PlanStatus::Optimal);
    let bound = plan.stats.bound.unwrap();
    assert!((bound - e.objective).abs() <= 1e-9 * e.objective);
}

#[test]
fn a_node_cap_keeps_the_plan_feasible_and_the_bound_admissible() {
    let settings = ContinuousBnbSettings {
        max_nodes: 1,
        ..ContinuousBnbSettings::default()
    };
    let mut capped = 0;
    for seed in 0..8 {
        let p = generated(500 + seed, 0);
        let ev = p.evaluator().unwrap();
        let plan = ContinuousBnb::new(settings.clone())
            .unwrap()
            .plan(&p, &Budget::unlimited())
            .unwrap();
        let e = ev.evaluate(&plan.controls);
        assert!(e.feasible, "seed {seed}");
        assert_eq!(plan.stats.nodes, 1, "seed {seed}");
        let ex = Exhaustive::new(LatticeSettings::default())
            .plan(&p, &Budget::unlimited())
            .unwrap();
        let bound = plan.stats.bound.unwrap();
        assert!(
            bound <= ex.objective.unwrap() * (1.0 + 1e-12),
            "seed {seed}"
        );
        if plan.status == PlanStatus::Heuristic {
            capped += 1;
        }
    }
    assert!(capped >= 4, "only {capped}/8 stopped short of optimality");
}

/// `kkt = "faer"` and `kkt = "qdldl"` solve the same problems to the same
/// optimum within the configured gap (both proven), and `auto` agrees too
/// (clarabel on every LP, `lp = "clarabel"`, so each LP factors with `kkt`).
#[cfg(feature = "faer")]
#[test]
fn faer_and_qdldl_kkt_reach_the_same_proven_optimum() {
    use castaway::planners::bnb_continuous::{KktMethod, LpMethod};
    let mut faer_lps = 0;
    for seed in 0..10 {
        let p = generated(2000 + seed, 1);
        let ev = p.evaluator().unwrap();
        let mut results = Vec::new();
        for kkt in [KktMethod::Qdldl, KktMethod::Faer, KktMethod::Auto] {
            let s = ContinuousBnbSettings {
                kkt,
                lp: LpMethod::Clarabel,
                ..ContinuousBnbSettings::default()
            };
            let plan = ContinuousBnb::new(s.clone())
                .unwrap()
                .plan(&p, &Budget::unlimited())
                .unwrap();
            assert!(ev.evaluate(&plan.controls).feasible, "seed {seed} {kkt:?}");
            if kkt == KktMethod::Faer {
                faer_lps += plan.stats.evaluations;
            }
            results.push((kkt, plan, s));
        }
        let (_, q, s) = &results[0];
        let jq = q.objective.unwrap();
        for (kkt, plan, _) in &results[1..] {
            let j = plan.objective.unwrap();
            assert_eq!(plan.status, q.status, "seed {seed} {kkt:?}");
            // Each plan lies within its gap of the other's bound.
            let tol = |v: f64| s.gap_abs + s.gap_rel * v.abs();
            assert!(
                j - q.stats.bound.unwrap() <= tol(j) + 1e-7 * j.abs(),
                "seed {seed} {kkt:?}: {j} vs {jq}"
            );
            assert!(
                jq - plan.stats.bound.unwrap() <= tol(jq) + 1e-7 * jq.abs(),
                "seed {seed} {kkt:?}"
            );
        }
    }
    assert!(faer_lps > 0);
}

/// Without the `faer` feature, `kkt = "faer"` is refused before any work,
/// naming the field and the feature.
#[cfg(not(feature = "faer"))]
#[test]
fn faer_kkt_is_refused_without_the_feature() {
    use castaway::planners::bnb_continuous::KktMethod;
    use castaway::planners::{PlanError, SolverConfig};
    let s = ContinuousBnbSettings {
        kkt: KktMethod::Faer,
        ..ContinuousBnbSettings::default()
    };
    assert!(matches!(
        ContinuousBnb::new(s),
        Err(PlanError::NotCompiled(_, "faer"))
    ));
    let text = "name = \"c\"\n[backend.bnb-continuous]\nkkt = \"faer\"\n";
    let cfg = SolverConfig::from_toml_str(text, "c.toml").unwrap();
    let e = cfg.check_compiled("c.toml").unwrap_err().to_string();
    assert!(
        e.contains("backend.bnb-continuous.kkt") && e.contains("--features faer"),
        "{e}"
    );
}

#[test]
fn an_unknown_kkt_method_is_refused_naming_the_field() {
    let text = "name = \"c\"\n[backend.bnb-continuous]\nkkt = \"lu\"\n";
    let e = castaway::planners::SolverConfig::from_toml_str(text, "c.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("kkt") && e.contains("c.toml"), "{e}");
}

/// The committed solver file with `extra` appended to its backend table.
fn committed_solver(extra: &str) -> castaway::planners::SolverConfig {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("solvers/bnb-continuous.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    castaway::planners::SolverConfig::from_toml_str(&format!("{text}\n{extra}\n"), "t.toml")
        .unwrap()
}

/// On every `mean` instance of the library (K = 3 and K = 5) with the committed
/// solver file: the dense simplex (the default) proves each plan optimal
/// within the configured gap before `max_nodes`, its plan is at or below the
/// stored lattice optimum, and clarabel on every LP (`lp = "clarabel"`) is the
/// oracle: each method's plan lies within the gap of the other's proven bound,
/// so neither bound cuts off the other's feasible plan.
#[test]
fn the_dense_simplex_proves_the_library_optimal_and_agrees_with_clarabel() {
    use castaway::planners::bnb_continuous::LpMethod;
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/instances");
    let lib = castaway::instances::load_dir(&dir).unwrap();
    let dense = committed_solver("");
    let clarabel = committed_solver("lp = \"clarabel\"");
    let castaway::planners::Backend::BnbContinuous(s) = &dense.backend else {
        panic!("not bnb-continuous");
    };
    assert_eq!(s.lp, LpMethod::DenseSimplex);
    let max_nodes = s.max_nodes as u64;
    let tol = |v: f64| s.gap_abs + s.gap_rel * v.abs();
    let mut checked = [0usize; 2];
    for inst in lib
        .iter()
        .filter(|i| i.problem.visibility == castaway::problem::Visibility::Mean)
    {
        let p = &inst.problem;
        let ev = p.evaluator().unwrap();
        let a = dense
            .build()
            .unwrap()
            .plan(p, &Budget::unlimited())
            .unwrap();
        let b = clarabel
            .build()
            .unwrap()
            .plan(p, &Budget::unlimited())
            .unwrap();
        let id = &inst.id;
        for plan in [&a, &b] {
            assert_eq!(plan.status, PlanStatus::Optimal, "{id}");
            assert!(
                plan.stats.nodes < max_nodes,
                "{id}: {} nodes",
                plan.stats.nodes
            );
            assert!(ev.evaluate(&plan.controls).feasible, "{id}");
        }
        let (ja, jb) = (a.objective.unwrap(), b.objective.unwrap());
        let (ba, bb) = (a.stats.bound.unwrap(), b.stats.bound.unwrap());
        assert!(ja - ba <= tol(ja), "{id}: gap not closed");
        assert!(
            ba <= jb + 1e-9 * jb.abs(),
            "{id}: dense bound {ba} > clarabel's plan {jb}"
        );
        assert!(
            bb <= ja + 1e-9 * ja.abs(),
            "{id}: clarabel bound {bb} > dense plan {ja}"
        );
        if let Some(opt) = &inst.optimum {
            assert!(
                ja <= opt.objective * (1.0 + 1e-9),
                "{id}: above the lattice optimum"
            );
        }
        checked[usize::from(p.horizon == 5)] += 1;
    }
    assert!(checked[0] >= 60 && checked[1] >= 60, "{checked:?}");
}

#[test]
fn an_unknown_lp_method_is_refused_naming_the_field() {
    let text = "name = \"c\"\n[backend.bnb-continuous]\nlp = \"interior\"\n";
    let e = castaway::planners::SolverConfig::from_toml_str(text, "c.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("lp") && e.contains("c.toml"), "{e}");
}
