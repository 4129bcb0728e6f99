//! Faults (`[faults]`): a drone that drops out stops planning, flying and
//! measuring; a drone that loses communication flies and plans but its
//! detections never reach the fusion; the draws of every stream stay aligned,
//! so the fault-free part of a mission is the fault-free mission.

use std::path::Path;

use castaway::planners::SolverConfig;
use castaway::scenario::{CommLoss, Dropout, Scenario};
use castaway::sim::{run_mission, MissionLog, MissionOptions};

fn mission(faults: impl FnOnce(&mut Scenario), steps: usize) -> (MissionLog, f64) {
    let mut s = Scenario::default();
    s.time.steps = steps as i64;
    s.clustering.cover_all = true;
    faults(&mut s);
    let loaded = s.prepare("faulty", Path::new(".")).expect("valid scenario");
    let solver = SolverConfig::resolve("greedy", Path::new("solvers")).unwrap();
    let out = run_mission(
        &loaded,
        &solver,
        MissionOptions {
            record: true,
            ..Default::default()
        },
    )
    .expect("mission runs");
    (out.log.expect("recorded"), out.metrics.avg_trace)
}

#[test]
fn a_dropped_drone_leaves_and_the_rest_flies_on() {
    let (clean, _) = mission(|_| {}, 60);
    let (log, _) = mission(
        |s| {
            s.faults.dropouts = vec![Dropout { agent: 1, step: 30 }];
        },
        60,
    );
    assert!(log.agents.iter().all(|r| r.agent != 1 || r.step < 30));
    assert!(log.solves.iter().all(|r| r.agent != 1 || r.step < 30));
    assert!(log
        .measurements
        .iter()
        .all(|m| m.agent != 1 || m.step <= 30));
    assert!(log.solves.iter().any(|r| r.agent == 0 && r.step >= 30));
    // Before the dropout the mission is the fault-free one.
    let before = |l: &MissionLog| -> Vec<(usize, usize, f64, f64)> {
        l.agents
            .iter()
            .filter(|r| r.step < 30)
            .map(|r| (r.step, r.agent, r.x, r.y))
            .collect()
    };
    assert_eq!(before(&clean), before(&log));
    assert!(clean.agents.iter().any(|r| r.agent == 1 && r.step >= 30));
}

#[test]
fn lost_communication_keeps_the_drone_flying_but_drops_its_detections() {
    let (clean, _) = mission(|_| {}, 80);
    let span = 10..70;
    let agent = clean
        .measurements
        .iter()
        .find(|m| span.contains(&m.step))
        .map(|m| m.agent)
        .expect("some drone detects in the span");
    let (log, _) = mission(
        |s| {
            s.faults.comm_loss = vec![CommLoss {
                agent,
                from: 10,
                to: 70,
            }];
        },
        80,
    );
    assert!(log
        .measurements
        .iter()
        .all(|m| m.agent != agent || !span.contains(&m.step)));
    assert!(log.agents.iter().any(|r| r.agent == agent && r.step >= 60));
    assert_eq!(
        clean.measurements.iter().filter(|m| m.step < 10).count(),
        log.measurements.iter().filter(|m| m.step < 10).count()
    );
}

#[test]
fn random_dropouts_come_from_the_faults_stream() {
    let run = |p: f64, seed: Option<u64>| {
        mission(
            |s| {
                s.faults.dropout_probability = p;
                s.seeds.faults = seed;
            },
            80,
        )
    };
    let (a, ja) = run(0.02, Some(5));
    let (b, jb) = run(0.02, Some(5));
    assert_eq!(a.agents.len(), b.agents.len());
    assert_eq!(ja, jb);
    let (all_gone, _) = run(1.0, None);
    // Every drone leaves at step 0: no plan, no row, no detection.
    assert!(all_gone.solves.is_empty() && all_gone.measurements.is_empty());
}

#[test]
fn faults_outside_their_ranges_are_refused_naming_the_field() {
    let bad = [
        (
            "[faults]\ndropouts = [{ agent = 5, step = 10 }]\n",
            "faults.dropouts[0].agent",
        ),
        (
            "[faults]\ndropouts = [{ agent = 0, step = 9999 }]\n",
            "faults.dropouts[0].step",
        ),
        (
            "[faults]\ndropout_probability = 1.5\n",
            "faults.dropout_probability",
        ),
        (
            "[faults]\ncomm_loss = [{ agent = 0, from = 50, to = 20 }]\n",
            "faults.comm_loss[0]",
        ),
    ];
    for (text, field) in bad {
        let s = Scenario::from_toml_str(text, "f.toml").unwrap();
        let Err(err) = s.prepare("f.toml", Path::new(".")) else {
            panic!("{field}: accepted");
        };
        let msg = err.to_string();
        assert!(msg.contains(field) && msg.contains("f.toml"), "{msg}");
    }
}
