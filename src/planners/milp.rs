//! `milp-*`: the linearised MIQP through good_lp (being written).

use serde::{Deserialize, Serialize};

use super::{PlanError, Planner};
use crate::scenario::{ScenarioError, Validator};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MilpSolver {
    Microlp,
    Cbc,
    Highs,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MilpSettings {
    pub solver: MilpSolver,
}

impl Default for MilpSettings {
    fn default() -> Self {
        MilpSettings {
            solver: MilpSolver::Microlp,
        }
    }
}

impl MilpSettings {
    pub fn validate(&self, _v: &Validator, _table: &str) -> Result<(), ScenarioError> {
        Ok(())
    }
}

pub fn build(_s: &MilpSettings) -> Result<Box<dyn Planner>, PlanError> {
    Err(PlanError::Backend {
        backend: "milp",
        reason: "not written yet".into(),
    })
}
