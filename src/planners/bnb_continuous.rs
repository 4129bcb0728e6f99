//! `bnb-continuous`: branch-and-bound on the NMIP (being written).

use serde::{Deserialize, Serialize};

use super::{Budget, Plan, PlanError, Planner};
use crate::problem::Problem;
use crate::scenario::{ScenarioError, Validator};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContinuousBnbSettings {
    pub levels: i64,
}

impl Default for ContinuousBnbSettings {
    fn default() -> Self {
        ContinuousBnbSettings { levels: 3 }
    }
}

impl ContinuousBnbSettings {
    pub fn validate(&self, v: &Validator, table: &str) -> Result<(), ScenarioError> {
        super::lattice::LatticeSettings {
            levels: self.levels,
        }
        .validate(v, table)
    }
}

pub struct ContinuousBnb {
    #[allow(dead_code)]
    settings: ContinuousBnbSettings,
}

impl ContinuousBnb {
    pub fn new(settings: ContinuousBnbSettings) -> ContinuousBnb {
        ContinuousBnb { settings }
    }
}

impl Planner for ContinuousBnb {
    fn name(&self) -> &str {
        "bnb-continuous"
    }
    fn plan(&mut self, _problem: &Problem, _budget: &Budget) -> Result<Plan, PlanError> {
        Err(PlanError::Backend {
            backend: "bnb-continuous",
            reason: "not written yet".into(),
        })
    }
}
