//! The sentences of every report's "What this shows": pure functions from the
//! numbers of the report's tables to markdown, by the rules of
//! docs/REPORTING.md ("Claims"), so that no sentence says more than its
//! numbers.
//!
//! - **Plans that flew** ([`FLOWN_SHARE_MIN`]): a figure of the closed loop
//!   belongs to a planner only where its own plans flew. A solver whose plans
//!   flew in fewer than 90 % of its solves (the rest flew a fallback, MODEL.md
//!   §7) is never called "best"; the sentence names it with its fallback count.
//! - **Loss-dominated** ([`LOSS_DOMINATED_SHARE`]): a solver that ends more
//!   than half of its missions with a lost castaway (MODEL.md §9) is never
//!   called "best"; when every solver does, no solver is, and the sentence
//!   compares the lost share of target-steps first.
//! - **Paired differences** ([`MIN_PAIRS`]): a difference is stated only when
//!   its 95 % interval excludes 1 over at least 5 paired seeds; "not
//!   significant" (≥ 5 pairs, the interval holds 1) and "fewer than 5 paired
//!   seeds" (not tested) are separate wordings.
//! - **Reductions** (sweeps): the lost share comes first, then the mean and
//!   median reductions, each worded by its interval ("falls", "rises", or
//!   "changes … not significant").
//! - **Fastest** (`castaway solve`): ranked by the shifted geometric mean only
//!   among solvers that attempted every instance, and called fastest only with
//!   a success share of at least 90 % (failures count at the time limit).

use std::collections::BTreeMap;

use super::markdown::{md_code, sig};

/// A planner's own plans must fly in at least this share of its solves for a
/// figure of the closed loop to be called its own ("best").
pub const FLOWN_SHARE_MIN: f64 = 0.9;
/// A solver whose missions end with a lost castaway in more than this share
/// of its missions is loss-dominated: never "best".
pub const LOSS_DOMINATED_SHARE: f64 = 0.5;
/// The fewest paired seeds for which a paired interval is read as a test.
pub const MIN_PAIRS: usize = 5;
/// In `castaway solve`, a solver is called fastest only if at least this
/// share of its attempted instances was solved.
pub const SOLVED_SHARE_MIN: f64 = 0.9;

/// An estimate with a two-sided 95 % confidence interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ci {
    pub estimate: f64,
    pub lo: f64,
    pub hi: f64,
}

impl Ci {
    /// `NaN` everywhere: no data.
    pub fn none() -> Ci {
        Ci {
            estimate: f64::NAN,
            lo: f64::NAN,
            hi: f64::NAN,
        }
    }
}

/// `est [lo, hi]` with 4 significant digits (the estimate alone without bounds).
pub fn fmt_ci(ci: &Ci) -> String {
    if ci.lo.is_finite() && ci.hi.is_finite() {
        format!("{} [{}, {}]", sig(ci.estimate), sig(ci.lo), sig(ci.hi))
    } else {
        sig(ci.estimate)
    }
}

/// A threshold of a rule as a whole percentage ("90").
fn rule_pct(share: f64) -> String {
    format!("{}", (100.0 * share).round() as i64)
}

/// One solver on one scenario of a comparison: the figures its claims use.
#[derive(Debug, Clone, PartialEq)]
pub struct SolverFigures {
    pub name: String,
    pub missions: usize,
    /// Median over missions of the average fused tr(P).
    pub median_avg_trace: f64,
    /// Missions whose final step has a lost castaway.
    pub lost_missions: usize,
    /// Mean over missions of the share of target-steps lost (0..=1).
    pub lost_share: f64,
    pub solves: u64,
    /// Solves after which a fallback flew instead of the solver's plan.
    pub fallbacks: u64,
}

impl SolverFigures {
    /// Share of solves whose own plan flew (NaN without a solve).
    pub fn flown_share(&self) -> f64 {
        if self.solves == 0 {
            f64::NAN
        } else {
            1.0 - self.fallbacks as f64 / self.solves as f64
        }
    }

    /// Whether its own plans flew in at least [`FLOWN_SHARE_MIN`] of its solves.
    pub fn plans_flew(&self) -> bool {
        self.flown_share() >= FLOWN_SHARE_MIN
    }

    /// Whether more than [`LOSS_DOMINATED_SHARE`] of its missions ended with a lost castaway.
    pub fn loss_dominated(&self) -> bool {
        self.missions > 0 && self.lost_missions as f64 > LOSS_DOMINATED_SHARE * self.missions as f64
    }

    /// Whether a figure of this solver may be called "best".
    pub fn qualifies(&self) -> bool {
        self.plans_flew() && !self.loss_dominated()
    }

    /// Why it does not qualify, as clauses ("the fallback flew …").
    fn reasons(&self) -> Vec<String> {
        let mut r = Vec::new();
        if !self.plans_flew() {
            r.push(format!(
                "the fallback flew instead of its plan in {} of its {} solves ({} %)",
                self.fallbacks,
                self.solves,
                sig(100.0 * self.fallbacks as f64 / self.solves.max(1) as f64)
            ));
        }
        if self.loss_dominated() {
            r.push(format!(
                "it ended {} of its {} missions with a lost castaway",
                self.lost_missions, self.missions
            ));
        }
        r
    }
}

/// Names as code spans joined by ", ".
fn names(list: &[&SolverFigures]) -> String {
    list.iter()
        .map(|s| md_code(&s.name))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The solvers with the smallest finite `key` (all of them on a tie).
fn lowest<'a>(
    list: &[&'a SolverFigures],
    key: impl Fn(&SolverFigures) -> f64,
) -> Vec<&'a SolverFigures> {
    let min = list
        .iter()
        .map(|s| key(s))
        .filter(|x| x.is_finite())
        .fold(f64::INFINITY, f64::min);
    if !min.is_finite() {
        return Vec::new();
    }
    list.iter().copied().filter(|s| key(s) == min).collect()
}

/// The qualifying condition as the sentences state it.
fn qualifying_rule() -> String {
    format!(
        "own plans flew in at least {} % of solves and at most {} % of missions ended with a lost castaway",
        rule_pct(FLOWN_SHARE_MIN),
        rule_pct(LOSS_DOMINATED_SHARE)
    )
}

/// The "best" clause of a scenario (docs/REPORTING.md, "Claims"): `None`
/// without a solver that has a finite median.
///
/// - every solver loss-dominated: no best; the lowest mean lost share named;
/// - the lowest median avg tr(P) by solvers that all qualify: "best";
/// - else: "lowest median avg tr(P): … but …" with each reason, and the best
///   of the solvers that qualify (or that none does).
pub fn best_clause(solvers: &[SolverFigures]) -> Option<String> {
    let ranked: Vec<&SolverFigures> = solvers
        .iter()
        .filter(|s| s.median_avg_trace.is_finite())
        .collect();
    if ranked.is_empty() {
        return None;
    }
    if ranked.iter().all(|s| s.loss_dominated()) {
        let least = lowest(&ranked, |s| s.lost_share);
        let each = ranked
            .iter()
            .map(|s| format!("{} {} of {}", md_code(&s.name), s.lost_missions, s.missions))
            .collect::<Vec<_>>()
            .join(", ");
        let least_text = if least.is_empty() {
            String::new()
        } else {
            format!(
                "; fewest target-steps lost: {} ({} %)",
                names(&least),
                sig(100.0 * least[0].lost_share)
            )
        };
        return Some(format!(
            "every solver lost castaways in most missions ({each} ended with a lost castaway), so no solver is best and avg tr(P) measures the losses{least_text}"
        ));
    }
    let low = lowest(&ranked, |s| s.median_avg_trace);
    let tied = if low.len() > 1 { "tied, " } else { "" };
    let median = sig(low[0].median_avg_trace);
    if low.iter().all(|s| s.qualifies()) {
        return Some(format!(
            "best {} ({tied}median avg tr(P) {median})",
            names(&low)
        ));
    }
    let why: Vec<String> = low
        .iter()
        .filter(|s| !s.qualifies())
        .map(|s| {
            let r = s.reasons().join(" and ");
            if low.len() > 1 {
                format!("for {} {r}", md_code(&s.name))
            } else {
                r
            }
        })
        .collect();
    let qualified: Vec<&SolverFigures> = ranked.iter().copied().filter(|s| s.qualifies()).collect();
    let best = lowest(&qualified, |s| s.median_avg_trace);
    let rest = if best.is_empty() {
        format!("no solver qualifies as best ({})", qualifying_rule())
    } else {
        format!(
            "best of the solvers whose {}: {} (median avg tr(P) {})",
            qualifying_rule(),
            names(&best),
            sig(best[0].median_avg_trace)
        )
    };
    Some(format!(
        "lowest median avg tr(P): {} ({tied}{median}), but {}, so that figure is not the planner's own; {rest}",
        names(&low),
        why.join("; ")
    ))
}

/// The clause on missions that ended with a lost castaway: none; some, in
/// at most half of each solver's missions (compare medians); or more than
/// half for some solver, whose median then counts the losses too.
pub fn lost_clause(solvers: &[SolverFigures]) -> String {
    let losing: Vec<String> = solvers
        .iter()
        .filter(|s| s.lost_missions > 0)
        .map(|s| format!("{} {} of {}", md_code(&s.name), s.lost_missions, s.missions))
        .collect();
    let most: Vec<&SolverFigures> = solvers.iter().filter(|s| s.loss_dominated()).collect();
    if losing.is_empty() {
        "no mission ended with a lost castaway".into()
    } else if most.is_empty() {
        format!(
            "missions ending with a lost castaway: {} (their means count the loss, so compare medians)",
            losing.join(", ")
        )
    } else {
        format!(
            "missions ending with a lost castaway: {} (more than half of the missions of {}, whose medians count the losses too)",
            losing.join(", "),
            names(&most)
        )
    }
}

/// The paired comparison of one solver with the reference on one scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct PairedFigures {
    pub name: String,
    /// Seeds both flew.
    pub pairs: usize,
    /// Geometric mean of the per-seed avg tr(P) ratios solver / reference.
    pub ratio: Ci,
    /// Whether the solver is loss-dominated on the scenario ([`SolverFigures::loss_dominated`]).
    pub loss_dominated: bool,
    /// Whether the reference is.
    pub reference_loss_dominated: bool,
    /// Whether the solver's own plans flew ([`SolverFigures::plans_flew`]).
    pub plans_flew: bool,
}

/// The clause on paired differences to `reference`: significant ones each
/// stated (with what qualifies them), then the solvers whose interval holds
/// 1, then those with fewer than [`MIN_PAIRS`] paired seeds.
pub fn paired_clause(reference: &str, reference_flew: bool, others: &[PairedFigures]) -> String {
    let r = md_code(reference);
    if others.is_empty() {
        return format!("no other solver to pair with {r}");
    }
    let mut parts = Vec::new();
    let mut not_significant = Vec::new();
    let mut too_few = Vec::new();
    for o in others {
        let name = md_code(&o.name);
        if o.pairs < MIN_PAIRS {
            too_few.push(format!("{name} ({})", o.pairs));
            continue;
        }
        let (lo, hi) = (o.ratio.lo, o.ratio.hi);
        if !(lo.is_finite() && hi.is_finite()) || (lo <= 1.0 && hi >= 1.0) {
            not_significant.push(format!(
                "{name} ({} [{}, {}])",
                sig(o.ratio.estimate),
                sig(lo),
                sig(hi)
            ));
            continue;
        }
        let mut s = format!(
            "{name} {} avg tr(P) than {r} (ratio {}, {} pairs)",
            if hi < 1.0 { "lower" } else { "higher" },
            fmt_ci(&o.ratio),
            o.pairs
        );
        if o.loss_dominated || o.reference_loss_dominated {
            s.push_str(&format!(
                ", but {} lost castaways in most missions, so the ratio measures the losses",
                match (o.loss_dominated, o.reference_loss_dominated) {
                    (true, true) => format!("{name} and {r}"),
                    (true, false) => name.clone(),
                    _ => r.clone(),
                }
            ));
        }
        if !o.plans_flew || !reference_flew {
            s.push_str(&format!(
                ", and the fallback flew for more than {} % of the solves of {}",
                rule_pct(1.0 - FLOWN_SHARE_MIN),
                match (o.plans_flew, reference_flew) {
                    (false, false) => format!("{name} and {r}"),
                    (false, true) => name.clone(),
                    _ => r.clone(),
                }
            ));
        }
        parts.push(s);
    }
    if !not_significant.is_empty() {
        parts.push(format!(
            "not significant at 95 % (the interval of the ratio to {r} holds 1): {}",
            not_significant.join(", ")
        ));
    }
    if !too_few.is_empty() {
        parts.push(format!(
            "fewer than {MIN_PAIRS} paired seeds, not tested: {}",
            too_few.join(", ")
        ));
    }
    parts.join("; ")
}

/// The closing count of missions that ended with a lost castaway.
pub fn lost_total_sentence(lost: usize, missions: usize, trace_xy_m2: f64, error_m: f64) -> String {
    format!(
        "{lost} of {missions} missions ended with a lost castaway (final fused tr(P_xy) > {trace_xy_m2} m² or error > {error_m} m)."
    )
}

/// A paired change between two fleet sizes of a sweep, pooled over castaway counts.
#[derive(Debug, Clone, PartialEq)]
pub struct ReductionFigures {
    pub from: u64,
    pub to: u64,
    pub pairs: usize,
    /// Reduction of the mean avg tr(P), %.
    pub mean: Ci,
    /// Reduction of the median avg tr(P), %.
    pub median: Ci,
    /// Mean share of target-steps lost at `from` and at `to`, %.
    pub lost_from: f64,
    pub lost_to: f64,
}

/// "falls by x % [lo, hi]", "rises by …" or "changes by … (not significant)".
fn change_words(r: &Ci) -> String {
    if r.lo > 0.0 {
        format!(
            "falls by {} % [{}, {}]",
            sig(r.estimate),
            sig(r.lo),
            sig(r.hi)
        )
    } else if r.hi < 0.0 {
        format!(
            "rises by {} % [{}, {}]",
            sig(-r.estimate),
            sig(-r.hi),
            sig(-r.lo)
        )
    } else {
        format!(
            "changes by {} % [{}, {}] (a reduction; the interval holds 0: not significant)",
            sig(r.estimate),
            sig(r.lo),
            sig(r.hi)
        )
    }
}

/// The sentence on a sweep's pooled reduction from `from` to `to` drones:
/// the lost share first, then the mean and the median by [`change_words`];
/// with fewer than [`MIN_PAIRS`] pairs, the estimates untested.
pub fn reduction_sentence(r: &ReductionFigures, title: &str, paper: &str) -> String {
    let lost = format!(
        "target-steps lost go from {} % to {} %",
        sig(r.lost_from),
        sig(r.lost_to)
    );
    if r.pairs < MIN_PAIRS {
        return format!(
            "From N = {} to {} drones{title}, pooled over C, with only {} paired missions (fewer than {MIN_PAIRS}, not tested): {lost}; the mean average covariance reduction is {} % and the median's {} % (paper: {paper}).",
            r.from,
            r.to,
            r.pairs,
            sig(r.mean.estimate),
            sig(r.median.estimate)
        );
    }
    format!(
        "From N = {} to {} drones{title}, pooled over C ({} paired missions): {lost}; the mean average covariance {} and its median {} (95 % paired-bootstrap intervals; paper: {paper}).",
        r.from,
        r.to,
        r.pairs,
        change_words(&r.mean),
        change_words(&r.median)
    )
}

/// The sentence on whose plans flew in a sweep of one solver.
pub fn own_plans_sentence(solver: &str, solves: u64, fallbacks: u64, title: &str) -> String {
    let name = md_code(solver);
    if solves == 0 {
        return format!("No solve was made{title}.");
    }
    if fallbacks == 0 {
        return format!("{name}'s own plans flew in all {solves} solves{title}.");
    }
    let share = fallbacks as f64 / solves as f64;
    let mut s = format!(
        "The fallback flew instead of {name}'s plan in {fallbacks} of {solves} solves{title} ({} %)",
        sig(100.0 * share)
    );
    if 1.0 - share < FLOWN_SHARE_MIN {
        s.push_str(&format!(
            ": more than {} %, so the figures are those of {name} with its fallback, not of {name} alone",
            rule_pct(1.0 - FLOWN_SHARE_MIN)
        ));
    }
    s.push('.');
    s
}

/// One solver of `castaway solve`: the figures its claims use.
#[derive(Debug, Clone, PartialEq)]
pub struct SolveFigures {
    pub name: String,
    pub attempted: usize,
    /// Instances of the run it did not attempt.
    pub skipped: usize,
    pub solved: usize,
    pub sgm_ratio: f64,
    pub claimed_optimal: usize,
    pub correct: usize,
}

impl SolveFigures {
    fn solved_share(&self) -> f64 {
        if self.attempted == 0 {
            f64::NAN
        } else {
            self.solved as f64 / self.attempted as f64
        }
    }
}

/// The sentences of `castaway solve`'s "What this shows": the fastest solver
/// by SGM among those that attempted every instance (only with a solved share
/// of at least [`SOLVED_SHARE_MIN`]), and the optimality claims.
pub fn solve_sentences(solvers: &[SolveFigures]) -> Vec<String> {
    let mut out = Vec::new();
    let full: Vec<&SolveFigures> = solvers
        .iter()
        .filter(|s| s.attempted > 0 && s.skipped == 0 && s.sgm_ratio.is_finite())
        .collect();
    let partial: Vec<String> = solvers
        .iter()
        .filter(|s| s.skipped > 0)
        .map(|s| {
            format!(
                "{} ({} of {})",
                md_code(&s.name),
                s.attempted,
                s.attempted + s.skipped
            )
        })
        .collect();
    let by_time = |list: &[&SolveFigures]| -> Option<f64> {
        list.iter()
            .map(|s| s.sgm_ratio)
            .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.min(x))))
    };
    if let Some(min) = by_time(&full) {
        let fastest: Vec<&&SolveFigures> = full.iter().filter(|s| s.sgm_ratio == min).collect();
        let list = fastest
            .iter()
            .map(|s| md_code(&s.name))
            .collect::<Vec<_>>()
            .join(", ");
        let low: Vec<&&SolveFigures> = fastest
            .iter()
            .copied()
            .filter(|s| s.solved_share() < SOLVED_SHARE_MIN)
            .collect();
        let mut s = if low.is_empty() {
            format!(
                "Fastest by the shifted geometric mean of wall time among the solvers that attempted every instance: {list} (SGM ratio {})",
                sig(min)
            )
        } else {
            format!(
                "Lowest shifted geometric mean of wall time among the solvers that attempted every instance: {list} (SGM ratio {}), but {} solved fewer than {} % of the instances it attempted ({}), so it is not called fastest",
                sig(min),
                if low.len() > 1 { "each" } else { "it" },
                rule_pct(SOLVED_SHARE_MIN),
                low.iter()
                    .map(|s| format!("{} {} of {}", md_code(&s.name), s.solved, s.attempted))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        };
        if !low.is_empty() {
            let solid: Vec<&SolveFigures> = full
                .iter()
                .copied()
                .filter(|s| s.solved_share() >= SOLVED_SHARE_MIN)
                .collect();
            match by_time(&solid) {
                Some(m) => s.push_str(&format!(
                    "; fastest of those that solved at least {} %: {} (SGM ratio {})",
                    rule_pct(SOLVED_SHARE_MIN),
                    solid
                        .iter()
                        .filter(|s| s.sgm_ratio == m)
                        .map(|s| md_code(&s.name))
                        .collect::<Vec<_>>()
                        .join(", "),
                    sig(m)
                )),
                None => s.push_str(&format!(
                    "; no solver that attempted every instance solved at least {} % of them",
                    rule_pct(SOLVED_SHARE_MIN)
                )),
            }
        }
        s.push_str("; every failure (an attempted instance without success) counts at the solver's time limit (or the run's largest wall time without one)");
        if !partial.is_empty() {
            s.push_str(&format!(
                "; not ranked, as they attempted only part of the instances: {}",
                partial.join(", ")
            ));
        }
        s.push('.');
        out.push(s);
    } else if !partial.is_empty() {
        out.push(format!(
            "No solver attempted every instance, so none is ranked by time (attempted: {}).",
            partial.join(", ")
        ));
    }
    let claims: Vec<&SolveFigures> = solvers.iter().filter(|s| s.claimed_optimal > 0).collect();
    if !claims.is_empty() {
        let wrong: Vec<String> = claims
            .iter()
            .filter(|s| s.correct < s.claimed_optimal)
            .map(|s| {
                format!(
                    "{} {} of {}",
                    md_code(&s.name),
                    s.claimed_optimal - s.correct,
                    s.claimed_optimal
                )
            })
            .collect();
        let each = claims
            .iter()
            .map(|s| format!("{} {}", md_code(&s.name), s.claimed_optimal))
            .collect::<Vec<_>>()
            .join(", ");
        out.push(if wrong.is_empty() {
            format!("Every optimality claim on an instance with a stored optimum reached it ({each} claims).")
        } else {
            format!(
                "Optimality claims that missed the stored optimum (or were infeasible): {}; claims made: {each}.",
                wrong.join(", ")
            )
        });
    }
    out
}

/// Missions of one cell that end with a lost castaway.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellLosses {
    pub castaways: u64,
    pub agents: u64,
    pub lost: usize,
    pub missions: usize,
}

/// Up to this many cells are named one by one in the opening paragraph;
/// beyond it they are summarised per castaway count so the paragraph stays
/// readable (the per-cell figures are in the tables below it).
pub const CELLS_NAMED_ONE_BY_ONE: usize = 6;

/// A list of grid cells for prose: each named when there are few, else
/// grouped by C with the fleet sizes as ranges ("C = 3: N = 1–10").
pub fn cells_text(cells: &[(u64, u64)], agents: &[u64]) -> String {
    if cells.len() <= CELLS_NAMED_ONE_BY_ONE {
        return cells
            .iter()
            .map(|(c, n)| format!("C = {c}, N = {n}"))
            .collect::<Vec<_>>()
            .join("; ");
    }
    let mut by_c: BTreeMap<u64, Vec<u64>> = BTreeMap::new();
    for &(c, n) in cells {
        by_c.entry(c).or_default().push(n);
    }
    by_c.iter()
        .map(|(c, ns)| format!("C = {c}: N {}", agents_text(ns, agents)))
        .collect::<Vec<_>>()
        .join("; ")
}

/// Fleet sizes as runs over the grid's own order: runs of consecutive grid
/// values become "1–4", single values stay.
pub fn agents_text(ns: &[u64], agents: &[u64]) -> String {
    if agents.iter().all(|a| ns.contains(a)) {
        return format!("= {}–{}", agents[0], agents[agents.len() - 1]);
    }
    let mut runs: Vec<(u64, u64)> = Vec::new();
    let mut previous_index: Option<usize> = None;
    for (i, a) in agents.iter().enumerate() {
        if !ns.contains(a) {
            continue;
        }
        match (runs.last_mut(), previous_index) {
            (Some(run), Some(p)) if p + 1 == i => run.1 = *a,
            _ => runs.push((*a, *a)),
        }
        previous_index = Some(i);
    }
    let parts: Vec<String> = runs
        .iter()
        .map(|&(a, b)| {
            if a == b {
                a.to_string()
            } else {
                format!("{a}–{b}")
            }
        })
        .collect();
    format!("∈ {{{}}}", parts.join(", "))
}

/// The opening paragraph's sentence on missions that end with a lost castaway:
/// the total, and either each cell (when few lose) or the totals per C with
/// the worst and best cell.
pub fn losses_sentence(cells: &[CellLosses], title: &str) -> String {
    let missions: usize = cells.iter().map(|c| c.missions).sum();
    let lost: usize = cells.iter().map(|c| c.lost).sum();
    if lost == 0 {
        return format!("No mission{title} ends with a lost castaway ({missions} missions).");
    }
    let losing: Vec<&CellLosses> = cells.iter().filter(|c| c.lost > 0).collect();
    let cell = |c: &CellLosses| {
        format!(
            "C = {}, N = {}: {} of {}",
            c.castaways, c.agents, c.lost, c.missions
        )
    };
    let detail = if losing.len() <= CELLS_NAMED_ONE_BY_ONE {
        losing
            .iter()
            .map(|c| cell(c))
            .collect::<Vec<_>>()
            .join("; ")
    } else {
        let mut by_c: BTreeMap<u64, (usize, usize)> = BTreeMap::new();
        for c in cells {
            let e = by_c.entry(c.castaways).or_default();
            e.0 += c.lost;
            e.1 += c.missions;
        }
        let share = |c: &CellLosses| c.lost as f64 / c.missions.max(1) as f64;
        let with_missions = cells.iter().filter(|c| c.missions > 0);
        let most = with_missions
            .clone()
            .max_by(|a, b| share(a).total_cmp(&share(b)))
            .map(cell)
            .unwrap_or_default();
        let fewest = with_missions
            .min_by(|a, b| share(a).total_cmp(&share(b)))
            .map(cell)
            .unwrap_or_default();
        format!(
            "by castaway count: {}; most in {most}, fewest in {fewest}; every cell in the track-loss table",
            by_c.iter()
                .map(|(c, (l, m))| format!("C = {c}: {l} of {m}"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    let verb = if lost == 1 { "ends" } else { "end" };
    format!("**{lost} of {missions} missions{title} {verb} with a lost castaway** ({detail}).")
}

/// The sentence on cells whose mean covariance is dominated by missions that
/// lost a castaway (more than half of the cell's summed avg tr(P)).
pub fn dominance_sentence(
    dominated: &[(u64, u64)],
    with_data: usize,
    agents: &[u64],
    title: &str,
) -> String {
    if dominated.is_empty() {
        format!("No cell's mean covariance{title} is dominated by missions that lost a castaway.")
    } else if dominated.len() == with_data {
        format!(
            "In every cell{title} ({with_data} of {with_data}) more than half of the mean covariance comes from missions that lost a castaway: there the mean measures losses, and the medians compare fleet sizes."
        )
    } else {
        format!(
            "In {} of {} cells{title} more than half of the mean covariance comes from missions that lost a castaway ({}): there the mean measures losses, and the medians compare fleet sizes.",
            dominated.len(),
            with_data,
            cells_text(dominated, agents)
        )
    }
}

/// The sentence on per-step minimum separations below the collision distance.
pub fn separation_sentence(below: u64, counted: u64, collision_m: f64, title: &str) -> String {
    format!(
        "{below} of {counted} per-step minimum separations{title} are below d_t = {collision_m} m (paper: none)."
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solver(name: &str, median: f64, lost: usize, solves: u64, fallbacks: u64) -> SolverFigures {
        SolverFigures {
            name: name.into(),
            missions: 5,
            median_avg_trace: median,
            lost_missions: lost,
            lost_share: lost as f64 / 10.0,
            solves,
            fallbacks,
        }
    }

    #[test]
    fn a_solver_that_wins_only_through_fallbacks_is_not_best() {
        let s = [
            solver("centroid", 1.0, 0, 1000, 502),
            solver("bnb", 2.0, 0, 1000, 0),
        ];
        let c = best_clause(&s).unwrap();
        assert!(!c.starts_with("best"), "{c}");
        assert!(c.starts_with("lowest median avg tr(P): `centroid` (1.000), but the fallback flew instead of its plan in 502 of its 1000 solves"), "{c}");
        assert!(
            c.contains("own plans flew in at least 90 % of solves"),
            "{c}"
        );
        assert!(c.ends_with(": `bnb` (median avg tr(P) 2.000)"), "{c}");
        // Exactly at the threshold, the plans flew.
        let s = [
            solver("centroid", 1.0, 0, 1000, 100),
            solver("bnb", 2.0, 0, 1000, 0),
        ];
        assert_eq!(
            best_clause(&s).unwrap(),
            "best `centroid` (median avg tr(P) 1.000)"
        );
        // Just past it, they did not.
        let s = [
            solver("centroid", 1.0, 0, 1000, 101),
            solver("bnb", 2.0, 0, 1000, 0),
        ];
        assert!(best_clause(&s).unwrap().starts_with("lowest"));
    }

    #[test]
    fn when_every_solver_loses_none_is_best_and_lost_share_comes_first() {
        let s = [
            solver("bnb", 30.0, 4, 100, 0),
            solver("greedy", 40.0, 5, 100, 0),
        ];
        let c = best_clause(&s).unwrap();
        assert!(!c.contains("best `"), "{c}");
        assert!(
            c.starts_with(
                "every solver lost castaways in most missions (`bnb` 4 of 5, `greedy` 5 of 5"
            ),
            "{c}"
        );
        assert!(
            c.ends_with("fewest target-steps lost: `bnb` (40.00 %)"),
            "{c}"
        );
        // Half the missions is not most.
        let s = [
            solver("bnb", 30.0, 2, 100, 0),
            solver("greedy", 40.0, 5, 100, 0),
        ];
        assert_eq!(
            best_clause(&s).unwrap(),
            "best `bnb` (median avg tr(P) 30.00)"
        );
    }

    #[test]
    fn a_loss_dominated_lowest_median_is_not_best() {
        let s = [solver("a", 1.0, 3, 100, 0), solver("b", 2.0, 0, 100, 0)];
        let c = best_clause(&s).unwrap();
        assert!(c.starts_with("lowest median avg tr(P): `a` (1.000), but it ended 3 of its 5 missions with a lost castaway"), "{c}");
        assert!(c.ends_with("`b` (median avg tr(P) 2.000)"), "{c}");
        let s = [solver("a", 1.0, 3, 100, 50)];
        let c = best_clause(&s).unwrap();
        assert!(c.contains("every solver lost castaways"), "{c}");
    }

    #[test]
    fn the_lost_clause_says_when_medians_count_losses_too() {
        let none = [solver("a", 1.0, 0, 1, 0)];
        assert_eq!(lost_clause(&none), "no mission ended with a lost castaway");
        let few = [solver("a", 1.0, 2, 1, 0)];
        assert!(lost_clause(&few).ends_with("so compare medians)"));
        let most = [solver("a", 1.0, 2, 1, 0), solver("b", 1.0, 3, 1, 0)];
        assert_eq!(
            lost_clause(&most),
            "missions ending with a lost castaway: `a` 2 of 5, `b` 3 of 5 (more than half of the missions of `b`, whose medians count the losses too)"
        );
    }

    #[test]
    fn ties_name_every_tied_solver() {
        let s = [
            solver("bnb", 1.5, 0, 10, 0),
            solver("exhaustive", 1.5, 0, 10, 0),
        ];
        assert_eq!(
            best_clause(&s).unwrap(),
            "best `bnb`, `exhaustive` (tied, median avg tr(P) 1.500)"
        );
        assert_eq!(best_clause(&[solver("x", f64::NAN, 0, 1, 0)]), None);
    }

    fn paired(name: &str, pairs: usize, lo: f64, hi: f64) -> PairedFigures {
        PairedFigures {
            name: name.into(),
            pairs,
            ratio: Ci {
                estimate: (lo + hi) / 2.0,
                lo,
                hi,
            },
            loss_dominated: false,
            reference_loss_dominated: false,
            plans_flew: true,
        }
    }

    #[test]
    fn not_significant_and_too_few_seeds_are_worded_apart() {
        let c = paired_clause("bnb", true, &[paired("greedy", 10, 0.9, 1.1)]);
        assert_eq!(
            c,
            "not significant at 95 % (the interval of the ratio to `bnb` holds 1): `greedy` (1.000 [0.9000, 1.100])"
        );
        let c = paired_clause("bnb", true, &[paired("greedy", 4, 1.5, 1.6)]);
        assert_eq!(c, "fewer than 5 paired seeds, not tested: `greedy` (4)");
        let c = paired_clause(
            "bnb",
            true,
            &[
                paired("greedy", 5, 1.1, 1.3),
                paired("mcts", 3, 0.5, 0.6),
                paired("x", 6, 0.9, 1.0),
            ],
        );
        assert_eq!(
            c,
            "`greedy` higher avg tr(P) than `bnb` (ratio 1.200 [1.100, 1.300], 5 pairs); \
             not significant at 95 % (the interval of the ratio to `bnb` holds 1): `x` (0.9500 [0.9000, 1.000]); \
             fewer than 5 paired seeds, not tested: `mcts` (3)"
        );
    }

    #[test]
    fn a_loss_dominated_or_fallback_difference_says_so() {
        let mut p = paired("greedy", 8, 0.5, 0.8);
        p.loss_dominated = true;
        p.plans_flew = false;
        let c = paired_clause("bnb", true, &[p]);
        assert!(c.starts_with("`greedy` lower avg tr(P) than `bnb`"), "{c}");
        assert!(
            c.contains(
                ", but `greedy` lost castaways in most missions, so the ratio measures the losses"
            ),
            "{c}"
        );
        assert!(
            c.ends_with("the fallback flew for more than 10 % of the solves of `greedy`"),
            "{c}"
        );
    }

    #[test]
    fn reductions_are_worded_by_their_interval() {
        let ci = |e: f64, lo: f64, hi: f64| Ci {
            estimate: e,
            lo,
            hi,
        };
        let mut r = ReductionFigures {
            from: 1,
            to: 2,
            pairs: 30,
            mean: ci(80.0, 70.0, 90.0),
            median: ci(-5.0, -8.0, -2.0),
            lost_from: 10.0,
            lost_to: 2.0,
        };
        let s = reduction_sentence(&r, "", "about 87 %");
        assert!(s.contains("target-steps lost go from 10.00 % to 2.000 %; the mean average covariance falls by 80.00 % [70.00, 90.00] and its median rises by 5.000 % [2.000, 8.000]"), "{s}");
        r.mean = ci(3.0, -1.0, 6.0);
        let s = reduction_sentence(&r, "", "about 87 %");
        assert!(s.contains("changes by 3.000 % [-1.000, 6.000] (a reduction; the interval holds 0: not significant)"), "{s}");
        r.pairs = 3;
        let s = reduction_sentence(&r, "", "about 87 %");
        assert!(
            s.contains("only 3 paired missions (fewer than 5, not tested)"),
            "{s}"
        );
        assert!(!s.contains("falls"), "{s}");
    }

    #[test]
    fn own_plans_of_a_sweep() {
        assert_eq!(
            own_plans_sentence("bnb", 100, 0, ""),
            "`bnb`'s own plans flew in all 100 solves."
        );
        let s = own_plans_sentence("c", 100, 11, "");
        assert!(s.ends_with("not of `c` alone."), "{s}");
        let s = own_plans_sentence("c", 100, 10, "");
        assert_eq!(
            s,
            "The fallback flew instead of `c`'s plan in 10 of 100 solves (10.00 %)."
        );
    }

    fn solve(
        name: &str,
        attempted: usize,
        skipped: usize,
        solved: usize,
        ratio: f64,
    ) -> SolveFigures {
        SolveFigures {
            name: name.into(),
            attempted,
            skipped,
            solved,
            sgm_ratio: ratio,
            claimed_optimal: 0,
            correct: 0,
        }
    }

    #[test]
    fn the_fastest_solver_must_solve_and_attempt_everything() {
        let s = solve_sentences(&[
            solve("centroid", 10, 0, 5, 1.0),
            solve("bnb", 10, 0, 10, 3.0),
            solve("milp", 5, 5, 5, 0.5),
        ]);
        assert!(s[0].starts_with("Lowest shifted geometric mean of wall time among the solvers that attempted every instance: `centroid` (SGM ratio 1.000), but it solved fewer than 90 % of the instances it attempted (`centroid` 5 of 10)"), "{}", s[0]);
        assert!(s[0].contains("so it is not called fastest; fastest of those that solved at least 90 %: `bnb` (SGM ratio 3.000); every failure"), "{}", s[0]);
        assert!(
            s[0].contains("counts at the solver's time limit"),
            "{}",
            s[0]
        );
        assert!(
            s[0].ends_with("only part of the instances: `milp` (5 of 10)."),
            "{}",
            s[0]
        );
        let s = solve_sentences(&[solve("bnb", 10, 0, 9, 1.0)]);
        assert!(
            s[0].starts_with("Fastest by the shifted geometric mean"),
            "{}",
            s[0]
        );
    }

    #[test]
    fn wrong_optimality_claims_are_named() {
        let mut a = solve("bnb", 10, 0, 10, 1.0);
        a.claimed_optimal = 10;
        a.correct = 10;
        let mut b = solve("milp", 10, 0, 10, 2.0);
        b.claimed_optimal = 8;
        b.correct = 7;
        let s = solve_sentences(&[a.clone()]);
        assert_eq!(s[1], "Every optimality claim on an instance with a stored optimum reached it (`bnb` 10 claims).");
        let s = solve_sentences(&[a, b]);
        assert!(s[1].starts_with("Optimality claims that missed the stored optimum (or were infeasible): `milp` 1 of 8"), "{}", s[1]);
    }

    #[test]
    fn few_cells_are_named_and_many_are_grouped_by_castaway_count() {
        let agents: Vec<u64> = (1..=10).collect();
        assert_eq!(
            cells_text(&[(3, 1), (4, 2)], &agents),
            "C = 3, N = 1; C = 4, N = 2"
        );
        let mut many: Vec<(u64, u64)> = (1..=10).map(|n| (3, n)).collect();
        many.extend([(4, 1), (4, 2), (4, 3), (4, 7), (5, 10)]);
        assert_eq!(
            cells_text(&many, &agents),
            "C = 3: N = 1–10; C = 4: N ∈ {1–3, 7}; C = 5: N ∈ {10}"
        );
    }

    #[test]
    fn the_losses_sentence_names_few_cells_and_summarises_many() {
        let cell = |c, n, lost| CellLosses {
            castaways: c,
            agents: n,
            lost,
            missions: 10,
        };
        assert_eq!(
            losses_sentence(&[cell(3, 1, 0), cell(3, 2, 0)], ""),
            "No mission ends with a lost castaway (20 missions)."
        );
        assert_eq!(
            losses_sentence(&[cell(3, 1, 4), cell(3, 2, 0)], ""),
            "**4 of 20 missions end with a lost castaway** (C = 3, N = 1: 4 of 10)."
        );
        let many: Vec<CellLosses> = (1..=8)
            .map(|n| cell(3, n, 9 - n as usize))
            .chain((1..=8).map(|n| cell(4, n, 1)))
            .collect();
        let text = losses_sentence(&many, " (sea = calm)");
        assert!(text.starts_with("**44 of 160 missions (sea = calm) end with a lost castaway**"));
        assert!(text.contains("C = 3: 36 of 80, C = 4: 8 of 80"), "{text}");
        assert!(text.contains("most in C = 3, N = 1: 8 of 10"), "{text}");
        assert!(text.contains("fewest in C = 3, N = 8: 1 of 10"), "{text}");
    }
}
