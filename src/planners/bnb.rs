//! `bnb`: branch-and-bound over the control lattice (being written).

use serde::{Deserialize, Serialize};

use super::{Budget, Plan, PlanError, Planner};
use crate::problem::Problem;
use crate::scenario::{ScenarioError, Validator};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BnbSettings {
    pub levels: i64,
}

impl Default for BnbSettings {
    fn default() -> Self {
        BnbSettings { levels: 3 }
    }
}

impl BnbSettings {
    pub fn validate(&self, v: &Validator, table: &str) -> Result<(), ScenarioError> {
        super::lattice::LatticeSettings {
            levels: self.levels,
        }
        .validate(v, table)
    }
}

pub struct BranchAndBound {
    #[allow(dead_code)]
    settings: BnbSettings,
}

impl BranchAndBound {
    pub fn new(settings: BnbSettings) -> BranchAndBound {
        BranchAndBound { settings }
    }
}

impl Planner for BranchAndBound {
    fn name(&self) -> &str {
        "bnb"
    }
    fn plan(&mut self, _problem: &Problem, _budget: &Budget) -> Result<Plan, PlanError> {
        Err(PlanError::Backend {
            backend: "bnb",
            reason: "not written yet".into(),
        })
    }
}
