//! The verified status of a plan: a backend's claim checked by the evaluator
//! (MODEL.md §7: "every backend's plan is scored by that evaluator").
//!
//! The closed loop ([`crate::sim`]) and the instance harness ([`crate::solve`])
//! share this one vocabulary, so `solves.csv` and `instances.csv` mean the same
//! thing by a status:
//!
//! | claim        | evaluator accepts | verified status              |
//! |--------------|-------------------|------------------------------|
//! | any `s`      | yes               | `s` (`optimal`, `heuristic`, …) |
//! | `optimal`    | no                | `claimed_optimal_infeasible` |
//! | `infeasible` | no                | `infeasible`                 |
//! | `failed`     | no                | `failed`                     |
//! | `unsupported`| (not evaluated)   | `unsupported`                |
//! | other `s`    | no                | `<s>_infeasible`             |
//!
//! A backend that returns `Err` is recorded as `failed`.

use crate::planners::PlanStatus;

/// The verified status of a plan whose backend claims `claim` and whose
/// controls the evaluator found `feasible` (or not).
pub fn verified_status(claim: PlanStatus, feasible: bool) -> String {
    match (claim, feasible) {
        (PlanStatus::Unsupported, _) => "unsupported".into(),
        (s, true) => s.as_str().to_string(),
        (PlanStatus::Optimal, false) => "claimed_optimal_infeasible".into(),
        (PlanStatus::Infeasible, false) => "infeasible".into(),
        (PlanStatus::Failed, false) => "failed".into(),
        (s, false) => format!("{}_infeasible", s.as_str()),
    }
}

/// Whether a verified status means "solved": the backend returned a plan it
/// stands behind (`optimal` or `heuristic`) and the evaluator accepted it.
pub fn is_solved(status: &str) -> bool {
    status == "optimal" || status == "heuristic"
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rejected_claim_is_named_after_the_claim() {
        assert_eq!(verified_status(PlanStatus::Optimal, true), "optimal");
        assert_eq!(
            verified_status(PlanStatus::Optimal, false),
            "claimed_optimal_infeasible"
        );
        assert_eq!(
            verified_status(PlanStatus::Heuristic, false),
            "heuristic_infeasible"
        );
        assert_eq!(
            verified_status(PlanStatus::TimeLimit, false),
            "time_limit_infeasible"
        );
        assert_eq!(verified_status(PlanStatus::Infeasible, false), "infeasible");
        assert!(is_solved("heuristic"));
        assert!(!is_solved("time_limit"));
        assert!(!is_solved("claimed_optimal_infeasible"));
    }
}
