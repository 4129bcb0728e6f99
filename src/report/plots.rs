//! SVG plots of one mission and of benchmark comparisons (being written).

use std::path::Path;

use crate::output::OutputError;
use crate::scenario::Scenario;
use crate::sim::MissionLog;

/// One line with an optional confidence band: points `(x, mean, lo, hi)`.
#[derive(Debug, Clone, PartialEq)]
pub struct BandSeries {
    /// Legend label.
    pub name: String,
    /// `(x, mean, lo, hi)`; non-finite entries are skipped.
    pub points: Vec<(f64, f64, f64, f64)>,
}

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

/// Lines with shaded bands (e.g. covariance vs fleet size); `log_y` for a log axis.
///
/// # Errors
/// I/O or drawing errors, naming the file.
pub fn line_band_svg(
    path: &Path,
    _title: &str,
    _x_label: &str,
    _y_label: &str,
    _series: &[BandSeries],
    _log_y: bool,
) -> Result<(), OutputError> {
    placeholder(path)
}

/// Empirical CDFs, one per series, with an optional vertical reference line.
///
/// # Errors
/// I/O or drawing errors, naming the file.
pub fn ecdf_svg(
    path: &Path,
    _title: &str,
    _x_label: &str,
    _series: &[(String, Vec<f64>)],
    _vline: Option<f64>,
) -> Result<(), OutputError> {
    placeholder(path)
}

/// Dolan–Moré performance profile from per-problem ratios `r = t / min_s t` (∞ for failures).
///
/// # Errors
/// I/O or drawing errors, naming the file.
pub fn performance_profile_svg(
    path: &Path,
    _title: &str,
    _series: &[(String, Vec<f64>)],
) -> Result<(), OutputError> {
    placeholder(path)
}

/// Distribution per category (box plot); `log_y` for a log axis.
///
/// # Errors
/// I/O or drawing errors, naming the file.
pub fn distribution_svg(
    path: &Path,
    _title: &str,
    _y_label: &str,
    _series: &[(String, Vec<f64>)],
    _log_y: bool,
) -> Result<(), OutputError> {
    placeholder(path)
}

fn placeholder(path: &Path) -> Result<(), OutputError> {
    crate::output::write_atomic(
        path,
        b"<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"10\" height=\"10\"></svg>\n",
    )
}
