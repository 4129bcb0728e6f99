//! The gap-versus-budget study (`castaway solve --budgets B1,B2,…`): how good
//! each backend's plan is when it must stop early.
//!
//! Every backend solves every frozen instance (MODEL.md §7, the library of
//! [`crate::instances`]) once per budget, with the work budget
//! `max_evaluations` of [`Budget`] (deterministic: the plan does not depend on
//! the machine, the load or `--jobs`) and no time limit. A budget is a number
//! of evaluations, `P%` (that share of the backend's own unlimited work on that
//! instance, rounded up: "bnb at 10 % of its full search") or `unlimited`. Each
//! plan is re-scored by the evaluator, and its relative gap to the stored
//! lattice optimum `J*` is `(J − J*)/|J*|` (paper eq. 7; `+∞` when the backend
//! returned no feasible plan within its budget).
//!
//! Written to `--out`: `budgets.csv` (one row per instance, solver and budget),
//! `report.md` (per horizon, solver and budget: the share solved to the optimum
//! within [`CORRECT_TOL`], the median and p95 gap, the median evaluations
//! spent), `gap-k<K>.svg` (median gap against the budget on log axes, the
//! band up to the p95; gaps below [`GAP_FLOOR`] are drawn at it, missing plans
//! at [`GAP_CEILING`]), `solved-k<K>.svg` (the solved share against the budget)
//! and `index.html`, the report as one self-contained page (its tables
//! sortable and filterable, the plots embedded; [`crate::report::html`]),
//! rendered with `report.md` from one [`report_document`].

use std::path::Path;

use serde::Serialize;

use crate::files::{write_atomic, write_csv, OutputError};
use crate::instances::{instance_planner_seed, Instance, CORRECT_TOL};
use crate::planners::{Limits, PlanStatus, PlannerEnv, SolverConfig};
use crate::report::chart::Chart;
use crate::report::document::{Document, Table};
use crate::report::html::{write_index, Extras};
use crate::report::markdown::md_code;
use crate::report::plots::{line_band_svg, BandSeries};
use crate::report::sections::cell_text;
use crate::scenario::ScenarioError;
use crate::verdict::{PlannerHandle, VerifiedStatus};

/// Gaps below this are drawn at it on the log axis (they count as solved).
pub const GAP_FLOOR: f64 = 1e-9;
/// Infinite gaps (no plan within the budget) are drawn at this height.
pub const GAP_CEILING: f64 = 10.0;

/// One budget of the study.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StudyBudget {
    /// A fixed number of evaluations.
    Evaluations(u64),
    /// A share (percent, (0, 100]) of the backend's own unlimited work.
    Share(f64),
    Unlimited,
}

impl StudyBudget {
    /// Parses one `--budgets` item.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming `--budgets` and the allowed forms.
    pub fn parse(text: &str) -> Result<StudyBudget, ScenarioError> {
        let t = text.trim();
        let bad = || {
            ScenarioError::invalid(
                "command line",
                "--budgets",
                format!(
                    "`{t}` is not a budget: give evaluations (1..={}), a share `P%` with P in (0, 100], or `unlimited`",
                    crate::planners::MAX_EVALUATIONS_LIMIT
                ),
            )
        };
        if t == "unlimited" {
            return Ok(StudyBudget::Unlimited);
        }
        if let Some(p) = t.strip_suffix('%') {
            let p: f64 = p.trim().parse().map_err(|_| bad())?;
            if !(p > 0.0 && p <= 100.0) {
                return Err(bad());
            }
            return Ok(StudyBudget::Share(p));
        }
        let n: i64 = t.parse().map_err(|_| bad())?;
        if !(1..=crate::planners::MAX_EVALUATIONS_LIMIT).contains(&n) {
            return Err(bad());
        }
        Ok(StudyBudget::Evaluations(n as u64))
    }

    /// Its label in tables and CSV.
    pub fn label(&self) -> String {
        match self {
            StudyBudget::Evaluations(n) => n.to_string(),
            StudyBudget::Share(p) => format!("{p}%"),
            StudyBudget::Unlimited => "unlimited".into(),
        }
    }
}

impl std::fmt::Display for StudyBudget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.label())
    }
}

/// One solve of the study.
#[derive(Debug, Clone, Serialize)]
pub struct BudgetRow {
    pub instance: String,
    pub horizon: usize,
    pub solver: String,
    pub budget: String,
    /// The evaluations allowed (empty when unlimited).
    pub max_evaluations: Option<u64>,
    /// The verified status ([`crate::verdict`]).
    pub status: VerifiedStatus,
    pub evaluations: u64,
    /// True J of the plan (empty without a feasible plan).
    pub objective: Option<f64>,
    pub optimum: f64,
    /// Relative gap to the optimum (empty without a feasible plan).
    pub gap: Option<f64>,
    /// Within [`CORRECT_TOL`] of the optimum.
    pub solved: bool,
    /// Why the backend gave no plan (a failure, a panic, a planner that cannot be built).
    pub error: Option<String>,
}

/// One (horizon, solver, budget) cell of the summary.
#[derive(Debug, Clone, PartialEq)]
pub struct BudgetCell {
    pub horizon: usize,
    pub solver: String,
    pub budget: String,
    pub instances: usize,
    pub with_plan: usize,
    pub solved: usize,
    /// Over every instance (`+∞` without a plan).
    pub median_gap: f64,
    pub p95_gap: f64,
    pub median_evaluations: f64,
}

/// One verified solve of `inst` by a fresh `cfg` planner (built in `env`)
/// within `max` evaluations.
fn one(
    inst: &Instance,
    cfg: &SolverConfig,
    max: Option<u64>,
    label: &str,
    env: &PlannerEnv,
) -> BudgetRow {
    let optimum = inst.optimum.as_ref().map_or(f64::NAN, |o| o.objective);
    let mut planner = PlannerHandle::new_in(cfg, env);
    planner.set_seed(instance_planner_seed(inst));
    let solve = planner.solve(&inst.problem, &Limits::unlimited().with_evaluations(max));
    let mut row = BudgetRow {
        instance: inst.id.clone(),
        horizon: inst.problem.horizon,
        solver: cfg.name.clone(),
        budget: label.to_string(),
        max_evaluations: max,
        status: solve.status,
        evaluations: solve.stats().evaluations,
        objective: None,
        optimum,
        gap: None,
        solved: false,
        error: solve.plan.is_none().then(|| solve.error.clone()).flatten(),
    };
    // A backend cut before its first incumbent returns placeholder controls:
    // no plan (the closed loop's fallback would fly).
    let placeholder = solve
        .plan
        .as_ref()
        .is_some_and(|p| p.status == PlanStatus::TimeLimit && p.objective.is_none());
    if let (Some(j), false, true) = (solve.objective(), placeholder, solve.feasible()) {
        row.objective = Some(j);
        let gap = (j - optimum) / optimum.abs().max(1e-300);
        row.gap = Some(gap);
        row.solved = gap <= CORRECT_TOL;
    }
    row
}

/// Solves every instance (with a stored optimum) with every solver at every budget.
/// Rows come in instance, solver, budget order whatever `jobs`.
///
/// # Errors
/// A thread pool that cannot start.
pub fn run_study(
    instances: &[Instance],
    solvers: &[SolverConfig],
    budgets: &[StudyBudget],
    jobs: usize,
) -> Result<Vec<BudgetRow>, String> {
    run_study_in(instances, solvers, budgets, jobs, &PlannerEnv::default())
}

/// [`run_study`] with the planners built in `env` (external planners: the
/// run's log folder and the pool whose children serve every solve).
///
/// # Errors
/// A thread pool that cannot start.
pub fn run_study_in(
    instances: &[Instance],
    solvers: &[SolverConfig],
    budgets: &[StudyBudget],
    jobs: usize,
    env: &PlannerEnv,
) -> Result<Vec<BudgetRow>, String> {
    let usable: Vec<&Instance> = instances.iter().filter(|i| i.optimum.is_some()).collect();
    let work = |inst: &&Instance| -> Vec<BudgetRow> {
        let mut rows = Vec::new();
        for cfg in solvers {
            if cfg
                .horizon
                .is_some_and(|h| h as usize != inst.problem.horizon)
            {
                continue;
            }
            let needs_full = budgets.iter().any(|b| matches!(b, StudyBudget::Share(_)));
            let full = needs_full.then(|| one(inst, cfg, None, "unlimited", env).evaluations);
            for b in budgets {
                let max = match *b {
                    StudyBudget::Evaluations(n) => Some(n),
                    StudyBudget::Share(p) => {
                        Some(((full.unwrap_or(0) as f64 * p / 100.0).ceil() as u64).max(1))
                    }
                    StudyBudget::Unlimited => None,
                };
                rows.push(one(inst, cfg, max, &b.label(), env));
            }
        }
        rows
    };
    let per: Vec<Vec<BudgetRow>> = if jobs > 1 {
        use rayon::prelude::*;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(jobs)
            .build()
            .map_err(|e| e.to_string())?;
        pool.install(|| usable.par_iter().map(work).collect())
    } else {
        usable.iter().map(work).collect()
    };
    Ok(per.into_iter().flatten().collect())
}

/// Type-7 quantile of sorted data that may end in `+∞` (no plan): an exact
/// order statistic is returned as is, so `∞` never turns into NaN.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    let w = pos - lo as f64;
    if w == 0.0 || sorted[lo] == sorted[hi] {
        sorted[lo]
    } else {
        sorted[lo] + w * (sorted[hi] - sorted[lo])
    }
}

/// The summary cells, in horizon, solver (first appearance), budget order.
pub fn summarise(rows: &[BudgetRow]) -> Vec<BudgetCell> {
    let mut keys: Vec<(usize, String, String)> = Vec::new();
    for r in rows {
        let k = (r.horizon, r.solver.clone(), r.budget.clone());
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    keys.sort_by_key(|k| k.0);
    keys.into_iter()
        .map(|(h, s, b)| {
            let cell: Vec<&BudgetRow> = rows
                .iter()
                .filter(|r| r.horizon == h && r.solver == s && r.budget == b)
                .collect();
            let mut gaps: Vec<f64> = cell
                .iter()
                .map(|r| r.gap.map_or(f64::INFINITY, |g| g.max(0.0)))
                .collect();
            gaps.sort_by(f64::total_cmp);
            let mut evals: Vec<f64> = cell.iter().map(|r| r.evaluations as f64).collect();
            evals.sort_by(f64::total_cmp);
            BudgetCell {
                horizon: h,
                solver: s,
                budget: b,
                instances: cell.len(),
                with_plan: cell.iter().filter(|r| r.gap.is_some()).count(),
                solved: cell.iter().filter(|r| r.solved).count(),
                median_gap: quantile(&gaps, 0.5),
                p95_gap: quantile(&gaps, 0.95),
                median_evaluations: quantile(&evals, 0.5),
            }
        })
        .collect()
}

fn fmt_gap(g: f64) -> String {
    if g.is_nan() {
        "—".into()
    } else if g.is_infinite() {
        "∞ (no plan)".into()
    } else if g <= CORRECT_TOL {
        "0".into()
    } else {
        format!("{g:.2e}")
    }
}

/// The study's report: the protocol, then per horizon its table, its two
/// figures and its budgets, then the note on MILP solvers.
pub fn report_document(cells: &[BudgetCell], budgets: &[StudyBudget], command: &str) -> Document {
    let mut doc = Document::new();
    doc.heading(1, "Gap to the exact optimum against the work budget");
    doc.paragraph(format!(
        "Made by {}. Each backend solves each frozen instance once per budget \
         (`max_evaluations`, counted in the evaluator's covariance steps, so every figure \
         reproduces on any machine and thread count; no time limit). Gap = (J − J*)/|J*| \
         against the stored lattice optimum J*; a plan within {CORRECT_TOL:e} counts as solved; \
         without a feasible plan the gap is ∞. `P%` budgets are that share of the backend's \
         own unlimited work on each instance. Solved share, median and p95 gap over every \
         instance.",
        md_code(command)
    ));
    let labels: Vec<String> = budgets.iter().map(StudyBudget::label).collect();
    for h in horizons(cells) {
        horizon_section(&mut doc, cells, h, &labels);
    }
    doc.paragraph(
        "`milp-*` solve one MILP per plan, counted as one evaluation: a work budget cannot \
         cut a MILP solver (its internal work is bounded by `time_limit_ms` only), so its \
         rows are the same at every budget.",
    );
    doc
}

/// The horizons of the cells, in their order.
fn horizons(cells: &[BudgetCell]) -> Vec<usize> {
    let mut horizons: Vec<usize> = cells.iter().map(|c| c.horizon).collect();
    horizons.dedup();
    horizons
}

/// One horizon's table (a row per solver and budget) and figures.
fn horizon_section(doc: &mut Document, cells: &[BudgetCell], h: usize, labels: &[String]) {
    doc.heading(2, format!("K = {h}"));
    let mut t = Table::new([
        "solver",
        "budget",
        "solved",
        "with a plan",
        "median gap",
        "p95 gap",
        "median evaluations",
    ]);
    for c in cells.iter().filter(|c| c.horizon == h) {
        t.row([
            cell_text(&c.solver),
            c.budget.clone(),
            format!(
                "{:.1} % ({}/{})",
                100.0 * c.solved as f64 / c.instances.max(1) as f64,
                c.solved,
                c.instances
            ),
            c.with_plan.to_string(),
            fmt_gap(c.median_gap),
            fmt_gap(c.p95_gap),
            format!("{:.0}", c.median_evaluations),
        ]);
    }
    doc.table(t);
    let [gap, solved] = charts(cells, h);
    doc.chart(
        format!("gap against budget, K = {h}"),
        format!("gap-k{h}.svg"),
        gap,
    );
    doc.chart(
        format!("solved share against budget, K = {h}"),
        format!("solved-k{h}.svg"),
        solved,
    );
    doc.paragraph(format!("Budgets: {}.", labels.join(", ")));
}

/// Writes `budgets.csv`, a `gap-k<K>.svg` and a `solved-k<K>.svg` per
/// horizon, then `report.md` and `index.html` (which embeds the plots).
///
/// # Errors
/// Any file that cannot be written.
pub fn write_study(
    out: &Path,
    rows: &[BudgetRow],
    budgets: &[StudyBudget],
    command: &str,
) -> Result<Vec<BudgetCell>, OutputError> {
    crate::files::create_folder(out)?;
    write_csv(&out.join("budgets.csv"), rows)?;
    let cells = summarise(rows);
    for h in horizons(&cells) {
        write_figures(out, &cells, h)?;
    }
    let doc = report_document(&cells, budgets, command);
    write_atomic(&out.join("report.md"), doc.markdown().as_bytes())?;
    write_index(&doc, out, &Extras::default())?;
    Ok(cells)
}

/// The series of one horizon's figures: per solver, the median gap with its
/// band to the p95, and the solved share, at each numeric budget; and the
/// budgets without a place on the x axis (a share, unlimited).
fn figure_series(
    cells: &[BudgetCell],
    h: usize,
) -> (Vec<BandSeries>, Vec<BandSeries>, Vec<String>) {
    let mut gap_series: Vec<BandSeries> = Vec::new();
    let mut solved_series: Vec<BandSeries> = Vec::new();
    let mut not_drawn: Vec<String> = Vec::new();
    for c in cells.iter().filter(|c| c.horizon == h) {
        // Only numeric budgets have a place on the x axis.
        let Ok(StudyBudget::Evaluations(n)) = StudyBudget::parse(&c.budget) else {
            if !not_drawn.contains(&c.budget) {
                not_drawn.push(c.budget.clone());
            }
            continue;
        };
        let x = (n as f64).log10();
        let idx = match gap_series.iter().position(|s| s.name == c.solver) {
            Some(i) => i,
            None => {
                for list in [&mut gap_series, &mut solved_series] {
                    list.push(BandSeries {
                        name: c.solver.clone(),
                        points: Vec::new(),
                    });
                }
                gap_series.len() - 1
            }
        };
        let shown = |g: f64| g.clamp(GAP_FLOOR, GAP_CEILING);
        let m = shown(c.median_gap);
        gap_series[idx].points.push((x, m, m, shown(c.p95_gap)));
        let share = 100.0 * c.solved as f64 / c.instances.max(1) as f64;
        solved_series[idx]
            .points
            .push((x, share, f64::NAN, f64::NAN));
    }
    (gap_series, solved_series, not_drawn)
}

/// The two figures of horizon `h` ([`figure_series`]): `gap-k<h>.svg` and
/// `solved-k<h>.svg`, as (file, title, x label, y label, series, log y).
/// Budgets without a place on the x axis are named in the titles, so that a
/// figure does not pass for all of them.
fn figures(
    cells: &[BudgetCell],
    h: usize,
) -> [(String, String, String, String, Vec<BandSeries>, bool); 2] {
    let (gap_series, solved_series, not_drawn) = figure_series(cells, h);
    let note = if not_drawn.is_empty() {
        String::new()
    } else {
        format!(
            " (budgets {} in the report's table only)",
            not_drawn.join(", ")
        )
    };
    let x_label = "evaluation budget, log10 (covariance steps)".to_string();
    [
        (
            format!("gap-k{h}.svg"),
            format!("Gap to the optimum vs work budget, K = {h}{note}"),
            x_label.clone(),
            format!(
                "median relative gap, band to p95 (log; 0 at {GAP_FLOOR:e}, no plan at {GAP_CEILING})"
            ),
            gap_series,
            true,
        ),
        (
            format!("solved-k{h}.svg"),
            format!("Share solved to the optimum vs work budget, K = {h}{note}"),
            x_label,
            "instances solved to the optimum (%)".to_string(),
            solved_series,
            false,
        ),
    ]
}

/// Draws the figures of horizon `h` ([`figures`]).
fn write_figures(out: &Path, cells: &[BudgetCell], h: usize) -> Result<(), OutputError> {
    for (file, title, x_label, y_label, series, log_y) in figures(cells, h) {
        line_band_svg(&out.join(file), &title, &x_label, &y_label, &series, log_y)?;
    }
    Ok(())
}

/// The interactive charts of horizon `h`, from the data of [`figures`].
fn charts(cells: &[BudgetCell], h: usize) -> [Chart; 2] {
    figures(cells, h).map(|(_, title, x_label, y_label, series, log_y)| {
        Chart::bands(&title, &x_label, &y_label, &series, log_y, None)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn budgets_parse_and_refuse_bad_forms() {
        assert_eq!(
            StudyBudget::parse("300").unwrap(),
            StudyBudget::Evaluations(300)
        );
        assert_eq!(StudyBudget::parse("10%").unwrap(), StudyBudget::Share(10.0));
        assert_eq!(
            StudyBudget::parse("unlimited").unwrap(),
            StudyBudget::Unlimited
        );
        for bad in ["0", "-5", "abc", "0%", "150%", ""] {
            let e = StudyBudget::parse(bad).unwrap_err().to_string();
            assert!(e.contains("--budgets"), "{e}");
        }
    }

    #[test]
    fn cells_count_solved_plans_and_missing_ones() {
        let row = |gap: Option<f64>| BudgetRow {
            instance: "i".into(),
            horizon: 3,
            solver: "s".into(),
            budget: "10".into(),
            max_evaluations: Some(10),
            status: VerifiedStatus::TimeLimit,
            evaluations: 10,
            objective: gap.map(|g| 1.0 + g),
            optimum: 1.0,
            gap,
            solved: gap.is_some_and(|g| g <= CORRECT_TOL),
            error: None,
        };
        let rows = vec![row(Some(0.0)), row(Some(0.5)), row(None)];
        let c = &summarise(&rows)[0];
        assert_eq!((c.instances, c.with_plan, c.solved), (3, 2, 1));
        assert_eq!(c.median_gap, 0.5);
        assert!(c.p95_gap.is_infinite());
    }
}
