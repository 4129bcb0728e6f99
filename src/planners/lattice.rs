//! The discrete control lattice (MODEL.md §8): per step and axis, `levels`
//! evenly spaced accelerations over `[−a_max, +a_max]`, so `levels³` controls per
//! step and `(levels³)^K` sequences. Controls are ordered lexicographically by
//! (x, y, z) level, which fixes how exact searches break ties.

use serde::{Deserialize, Serialize};

use crate::model::uav::{Control, UavModel};
use crate::scenario::{ScenarioError, Validator};

/// Lattice resolution, shared by every lattice backend.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LatticeSettings {
    /// Acceleration levels per axis (≥ 2).
    pub levels: i64,
}

impl Default for LatticeSettings {
    fn default() -> Self {
        LatticeSettings { levels: 3 }
    }
}

/// The lattice sizes every backend accepts, in levels per axis: the one
/// range that every `levels` (and `seed_levels`) setting is validated
/// against ([`check_levels`]) and clamped into ([`levels_of`]).
pub const LEVELS: std::ops::RangeInclusive<i64> = 2..=9;

/// Checks a levels setting at `field` against [`LEVELS`].
///
/// # Errors
/// [`ScenarioError::Invalid`] naming the field and the range.
pub fn check_levels(v: &Validator, field: &str, levels: i64) -> Result<(), ScenarioError> {
    if !LEVELS.contains(&levels) {
        return Err(v.err(
            field,
            format!("{levels} is outside {}..={}", LEVELS.start(), LEVELS.end()),
        ));
    }
    Ok(())
}

/// The levels per axis a backend plans with for the setting `levels`: the
/// setting itself once validated; a value outside [`LEVELS`] (settings built
/// in code, never from a file) is clamped into it, the same for every backend.
pub fn levels_of(levels: i64) -> usize {
    levels.clamp(*LEVELS.start(), *LEVELS.end()) as usize
}

impl LatticeSettings {
    pub fn validate(&self, v: &Validator, table: &str) -> Result<(), ScenarioError> {
        check_levels(v, &format!("{table}.levels"), self.levels)
    }
}

/// The controls of one lattice step.
#[derive(Debug, Clone, PartialEq)]
pub struct Lattice {
    pub controls: Vec<Control>,
}

impl Lattice {
    /// The lattice of the validated setting `levels` ([`levels_of`]) for a UAV.
    pub fn of_setting(levels: i64, uav: &UavModel) -> Lattice {
        Lattice::new(levels_of(levels), uav)
    }

    /// The lattice of `levels` per axis for a UAV (forces m·a).
    pub fn new(levels: usize, uav: &UavModel) -> Lattice {
        let f = uav.max_force();
        let values: Vec<f64> = (0..levels)
            .map(|i| {
                if levels == 1 {
                    0.0
                } else {
                    -f + 2.0 * f * i as f64 / (levels - 1) as f64
                }
            })
            .collect();
        let mut controls = Vec::with_capacity(levels.pow(3));
        for &ux in &values {
            for &uy in &values {
                for &uz in &values {
                    controls.push([ux, uy, uz]);
                }
            }
        }
        Lattice { controls }
    }

    pub fn len(&self) -> usize {
        self.controls.len()
    }
    pub fn is_empty(&self) -> bool {
        self.controls.is_empty()
    }

    /// Index of the zero control (odd level counts only).
    pub fn zero_index(&self) -> Option<usize> {
        self.controls.iter().position(|u| *u == [0.0; 3])
    }

    /// The `r`-th control tried for the last step of a plan, which moves nothing
    /// within the horizon: the zero control first (coasting), then the others in
    /// lattice order. `zero` is [`Lattice::zero_index`].
    #[inline]
    pub fn last_step_index(r: usize, zero: Option<usize>) -> usize {
        match zero {
            Some(z) if r == 0 => z,
            Some(z) if r <= z => r - 1,
            _ => r,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::UavConfig;

    #[test]
    fn default_lattice_has_27_controls_including_zero() {
        let l = Lattice::new(3, &UavModel::new(&UavConfig::default(), 1.0));
        assert_eq!(l.len(), 27);
        assert_eq!(l.controls[0], [-7.0, -7.0, -7.0]);
        assert_eq!(l.controls[13], [0.0, 0.0, 0.0]);
        assert_eq!(l.controls[26], [7.0, 7.0, 7.0]);
    }
}
