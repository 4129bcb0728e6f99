//! SVG plots of one mission (being written).

use std::path::Path;

use crate::output::OutputError;
use crate::scenario::Scenario;
use crate::sim::MissionLog;

/// Writes `mission.svg`, `altitude.svg` and `covariance.svg` into `dir`.
///
/// # Errors
/// I/O or drawing errors, naming the file.
pub fn write_mission_plots(
    _dir: &Path,
    _scenario: &Scenario,
    _log: &MissionLog,
) -> Result<(), OutputError> {
    Ok(())
}
