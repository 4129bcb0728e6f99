//! The per-step rows of a mission as fast CSV rows ([`crate::files::rows`]):
//! `agents.csv`, `targets.csv`, `measurements.csv`, `plans.csv` and
//! `solves.csv` hold the bytes the csv
//! crate writes for these serde rows (tests compare them). The fields are
//! destructured in full, so a field added to a row type fails to compile
//! here until it is written too.

use crate::files::rows::{CsvRow, RowWriter};
use crate::metrics::SolveRecord;
use crate::sim::{AgentRow, MeasurementRow, PlanRow, TargetRow};

impl CsvRow for SolveRecord {
    const HEADER: &'static [&'static str] = &[
        "step",
        "agent",
        "solver",
        "status",
        "wall_us",
        "cpu_us",
        "nodes",
        "evaluations",
        "objective",
        "bound",
        "surrogate",
        "feasible",
        "fallback",
        "applied_objective",
        "violation",
        "error",
        "targets",
        "child_cpu_us",
        "pipe_us",
    ];
    fn write_fields(&self, w: &mut RowWriter<'_>) {
        let SolveRecord {
            step,
            agent,
            ref solver,
            status,
            wall_us,
            cpu_us,
            nodes,
            evaluations,
            objective,
            bound,
            surrogate,
            feasible,
            fallback,
            applied_objective,
            ref violation,
            ref error,
            targets,
            child_cpu_us,
            pipe_us,
        } = *self;
        w.usize(step);
        w.usize(agent);
        w.text(solver);
        w.text(status.as_str());
        w.f64(wall_us);
        w.opt_f64(cpu_us);
        w.uint(nodes);
        w.uint(evaluations);
        for v in [objective, bound, surrogate] {
            w.opt_f64(v);
        }
        w.bool(feasible);
        w.text(fallback.as_str());
        w.opt_f64(applied_objective);
        w.opt_text(violation.as_deref());
        w.opt_text(error.as_deref());
        w.usize(targets);
        w.opt_f64(child_cpu_us);
        w.opt_f64(pipe_us);
    }
}

impl CsvRow for AgentRow {
    const HEADER: &'static [&'static str] = &[
        "step", "agent", "x", "y", "z", "vx", "vy", "vz", "ux", "uy", "uz", "cluster",
    ];
    fn write_fields(&self, w: &mut RowWriter<'_>) {
        let AgentRow {
            step,
            agent,
            x,
            y,
            z,
            vx,
            vy,
            vz,
            ux,
            uy,
            uz,
            cluster,
        } = *self;
        w.usize(step);
        w.usize(agent);
        for v in [x, y, z, vx, vy, vz] {
            w.f64(v);
        }
        for u in [ux, uy, uz] {
            w.opt_f64(u);
        }
        w.opt_usize(cluster);
    }
}

impl CsvRow for TargetRow {
    const HEADER: &'static [&'static str] = &[
        "step",
        "target",
        "x_true",
        "y_true",
        "z_true",
        "x_est",
        "y_est",
        "vx_est",
        "vy_est",
        "p_xx",
        "p_xy",
        "p_yy",
        "trace_p",
        "detections",
    ];
    fn write_fields(&self, w: &mut RowWriter<'_>) {
        let TargetRow {
            step,
            target,
            x_true,
            y_true,
            z_true,
            x_est,
            y_est,
            vx_est,
            vy_est,
            p_xx,
            p_xy,
            p_yy,
            trace_p,
            detections,
        } = *self;
        w.usize(step);
        w.usize(target);
        for v in [x_true, y_true, z_true] {
            w.f64(v);
        }
        // A stale track's estimate repeats from step to step (its velocity
        // nearly always): each castaway's last text is kept.
        for (k, v) in [x_est, y_est, vx_est, vy_est].into_iter().enumerate() {
            w.f64_memo(target.saturating_mul(4).saturating_add(k), v);
        }
        // The filters keep the axes alike, so p_yy is usually p_xx; the
        // castaways no drone has seen yet share one covariance, step by step.
        let xx = w.f64_recent_kept(p_xx);
        w.f64(p_xy);
        w.f64_or_copy(p_yy, p_xx, xx);
        w.f64_recent(trace_p);
        w.usize(detections);
    }
}

impl CsvRow for MeasurementRow {
    const HEADER: &'static [&'static str] = &["step", "agent", "target", "y_x", "y_y", "sigma"];
    fn write_fields(&self, w: &mut RowWriter<'_>) {
        let MeasurementRow {
            step,
            agent,
            target,
            y_x,
            y_y,
            sigma,
        } = *self;
        w.usize(step);
        w.usize(agent);
        w.usize(target);
        w.f64(y_x);
        w.f64(y_y);
        // One noise level per drone and step: the same value, row after row.
        w.f64_recent(sigma);
    }
}

impl CsvRow for PlanRow {
    const HEADER: &'static [&'static str] = &[
        "step", "agent", "kind", "other", "k", "ux", "uy", "uz", "x", "y", "z",
    ];
    fn write_fields(&self, w: &mut RowWriter<'_>) {
        let PlanRow {
            step,
            agent,
            kind,
            other,
            k,
            ux,
            uy,
            uz,
            x,
            y,
            z,
        } = *self;
        w.usize(step);
        w.usize(agent);
        w.word(kind);
        w.opt_usize(other);
        w.usize(k);
        // Every drone records the plans it saw: the same values, again.
        for v in [ux, uy, uz, x, y, z] {
            w.opt_f64_recent(v);
        }
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use proptest::prelude::*;

    use super::*;
    use crate::files::csv_bytes;
    use crate::files::rows::rows_bytes;

    fn float() -> impl Strategy<Value = f64> {
        prop_oneof![
            any::<u64>().prop_map(f64::from_bits),
            (-1e4..1e4f64, -20i32..20).prop_map(|(m, e)| m * 10f64.powi(e)),
            Just(0.0),
            Just(f64::NAN),
        ]
    }

    /// Texts of every kind a name or an error message could hold.
    fn hostile() -> impl Strategy<Value = String> {
        prop_oneof![
            "[a-z0-9_.:@+-]{0,12}",
            "[ -~]{0,16}",
            any::<String>(),
            prop::sample::select(vec![
                String::new(),
                " ".to_string(),
                "a,b".to_string(),
                "say \"hi\"".to_string(),
                "line\nbreak".to_string(),
                "cr\rlf".to_string(),
                "\ttab".to_string(),
                "#comment".to_string(),
                "é, ü".to_string(),
                "\"".to_string(),
            ]),
        ]
    }

    fn same<T: CsvRow + serde::Serialize>(rows: &[T]) -> Result<(), TestCaseError> {
        let fast = rows_bytes(rows);
        let serde = csv_bytes(Path::new("rows.csv"), rows).unwrap();
        prop_assert_eq!(
            String::from_utf8_lossy(&fast),
            String::from_utf8_lossy(&serde)
        );
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        /// Solve rows with hostile texts (quotes, commas, line breaks, tabs,
        /// spaces, non-ASCII, empty) as solver names, violations and errors.
        #[test]
        fn solve_rows_equal_the_serde_bytes(
            rows in prop::collection::vec(
                (any::<(u32, u16, u64, u64, bool, u8)>(),
                 prop::collection::vec(float(), 1),
                 prop::collection::vec(prop::option::of(float()), 6),
                 (0..11usize, 0..6usize),
                 (hostile(), prop::option::of(hostile()), prop::option::of(hostile()))),
                0..8,
            )
        ) {
            use crate::verdict::{Fallback, VerifiedStatus};
            let fallbacks = [
                Fallback::None, Fallback::Shifted, Fallback::Brake,
                Fallback::SafeLattice, Fallback::SafeFirstStep, Fallback::NoSafeAction,
            ];
            let rows: Vec<SolveRecord> = rows
                .into_iter()
                .map(|((step, agent, nodes, evaluations, feasible, targets), wall, o, (st, fb), (solver, violation, error))| SolveRecord {
                    step: step as usize,
                    agent: agent as usize,
                    solver,
                    status: VerifiedStatus::ALL[st],
                    wall_us: wall[0],
                    cpu_us: o[0],
                    nodes,
                    evaluations,
                    objective: o[1],
                    bound: o[2],
                    surrogate: o[3],
                    feasible,
                    fallback: fallbacks[fb],
                    applied_objective: o[4],
                    violation,
                    error,
                    targets: usize::from(targets),
                    child_cpu_us: o[5],
                    pipe_us: o[0].map(|x| -x),
                })
                .collect();
            same(&rows)?;
        }

        #[test]
        fn agent_rows_equal_the_serde_bytes(
            rows in prop::collection::vec(
                (any::<u32>(), any::<u16>(), prop::collection::vec(float(), 6),
                 prop::collection::vec(prop::option::of(float()), 3), prop::option::of(any::<u16>())),
                0..8,
            )
        ) {
            let rows: Vec<AgentRow> = rows
                .into_iter()
                .map(|(step, agent, s, u, cluster)| AgentRow {
                    step: step as usize,
                    agent: agent as usize,
                    x: s[0], y: s[1], z: s[2], vx: s[3], vy: s[4], vz: s[5],
                    ux: u[0], uy: u[1], uz: u[2],
                    cluster: cluster.map(usize::from),
                })
                .collect();
            same(&rows)?;
        }

        #[test]
        fn target_rows_equal_the_serde_bytes(
            rows in prop::collection::vec(
                (any::<u32>(), any::<u32>(), prop::collection::vec(float(), 11), any::<u8>()),
                0..8,
            )
        ) {
            let rows: Vec<TargetRow> = rows
                .into_iter()
                .map(|(step, target, f, detections)| TargetRow {
                    step: step as usize,
                    target: target as usize,
                    x_true: f[0], y_true: f[1], z_true: f[2], x_est: f[3], y_est: f[4],
                    vx_est: f[5], vy_est: f[6], p_xx: f[7], p_xy: f[8],
                    // Equal diagonals half the time (the copied text).
                    p_yy: if detections % 2 == 0 { f[7] } else { f[9] },
                    trace_p: f[10],
                    detections: detections as usize,
                })
                .collect();
            same(&rows)?;
        }

        /// Few castaways over many steps with values drawn from a small pool
        /// (a zero of each sign, NaNs of two payloads): the memo's copies.
        #[test]
        fn repeated_target_values_equal_the_serde_bytes(
            rows in prop::collection::vec(
                (0usize..3, prop::collection::vec(0usize..6, 4), float()),
                1..40,
            )
        ) {
            let pool = [0.0, -0.0, 1.5, f64::NAN, f64::from_bits(0x7ff8_0000_0000_0001), -3.25e-7];
            let rows: Vec<TargetRow> = rows
                .into_iter()
                .enumerate()
                .map(|(step, (target, e, f))| TargetRow {
                    step,
                    target,
                    x_true: f, y_true: f, z_true: f,
                    x_est: pool[e[0]], y_est: pool[e[1]], vx_est: pool[e[2]], vy_est: pool[e[3]],
                    p_xx: f, p_xy: 0.0, p_yy: f, trace_p: f,
                    detections: 0,
                })
                .collect();
            same(&rows)?;
        }

        #[test]
        fn measurement_rows_equal_the_serde_bytes(
            rows in prop::collection::vec(
                (any::<u32>(), any::<u16>(), any::<u32>(), float(), float(), float()),
                0..8,
            )
        ) {
            let rows: Vec<MeasurementRow> = rows
                .into_iter()
                .map(|(step, agent, target, y_x, y_y, sigma)| MeasurementRow {
                    step: step as usize,
                    agent: agent as usize,
                    target: target as usize,
                    y_x, y_y, sigma,
                })
                .collect();
            same(&rows)?;
        }

        #[test]
        fn plan_rows_equal_the_serde_bytes(
            rows in prop::collection::vec(
                (any::<u32>(), any::<u16>(), 0..3usize, prop::option::of(any::<u16>()), any::<u8>(),
                 prop::collection::vec(prop::option::of(float()), 6)),
                0..8,
            )
        ) {
            let rows: Vec<PlanRow> = rows
                .into_iter()
                .map(|(step, agent, kind, other, k, f)| PlanRow {
                    step: step as usize,
                    agent: agent as usize,
                    kind: ["applied", "rejected", "seen"][kind],
                    other: other.map(usize::from),
                    k: k as usize,
                    ux: f[0], uy: f[1], uz: f[2], x: f[3], y: f[4], z: f[5],
                })
                .collect();
            same(&rows)?;
        }
    }
}
