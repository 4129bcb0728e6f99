//! Down-looking camera: footprint, detection probability and measurement noise
//! (paper eq. 3–5, MODEL.md §4).
//!
//! Footprint half-extents `l_x = z·tan(θ/2)`, `l_y = z·tan(φ/2)`, centred under
//! the UAV and axis-aligned. Detection probability `p(z)` is 1 up to `α1`,
//! `p_min` from `α2` and linear in between; the noise standard deviation is
//! `σ(z) = ζ·z/p(z)`.
//!
//! The scenario's `[camera]` and `[detection]` tables are defined here, with
//! the model that reads them; `crate::scenario` re-exports them.

use serde::{Deserialize, Serialize};

/// Camera field of view (MODEL.md §4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Horizontal field of view θ along x (degrees).
    pub fov_x_deg: f64,
    /// Vertical field of view φ along y (degrees).
    pub fov_y_deg: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            fov_x_deg: 30.0,
            fov_y_deg: 20.0,
        }
    }
}

/// Whether a detection says which castaway it is (`detection.identity`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Identity {
    /// Every detection names its castaway and there are no false alarms
    /// (the paper: "assuming agents can differentiate between targets").
    #[default]
    Known,
    /// Detections are anonymous points, mixed with the clutter's false
    /// alarms; each drone's tracker associates them
    /// (`estimator.association`, [`crate::estimate::association`]).
    Unknown,
}

impl Identity {
    pub fn is_known(&self) -> bool {
        *self == Identity::Known
    }
    pub fn name(self) -> &'static str {
        match self {
            Identity::Known => "known",
            Identity::Unknown => "unknown",
        }
    }
}

/// The clutter density of a moderate sea (Beaufort 4, sea state 3–4) for a
/// visual detector looking down: 10⁻³ false alarms per m² of footprint per
/// frame, a detection per whitecap patch of about 3 m² at the whitecap
/// coverage 3.84·10⁻⁶·U^3.41 = 2.9·10⁻³ of Monahan and O'Muircheartaigh
/// (1980) at U = 7 m/s (README, "Clutter and data association"; the value a
/// user switches on with `clutter_density`, not the default, which is none).
pub const MODERATE_SEA_CLUTTER_DENSITY: f64 = 1e-3;

/// Largest `detection.clutter_density` (false alarms per m² per frame).
pub const MAX_CLUTTER_DENSITY: f64 = 0.1;

/// Detection probability and measurement noise (MODEL.md §4), and the
/// measurement-origin model (identity and clutter).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectionConfig {
    pub alpha1: f64,
    pub alpha2: f64,
    pub p_min: f64,
    /// Noise scale ζ in σ(z) = ζ·z/p(z).
    pub zeta: f64,
    /// Whether detections name their castaway (written only when `unknown`).
    #[serde(skip_serializing_if = "Identity::is_known")]
    pub identity: Identity,
    /// False alarms per m² of footprint per frame: a Poisson number of
    /// points uniform in each reporting drone's footprint, drawn from the
    /// `clutter` stream (0, none, by default; written only when set; needs
    /// `identity = "unknown"`).
    #[serde(skip_serializing_if = "is_zero")]
    pub clutter_density: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

impl Default for DetectionConfig {
    fn default() -> Self {
        DetectionConfig {
            alpha1: 10.0,
            alpha2: 100.0,
            p_min: 0.25,
            zeta: 0.005,
            identity: Identity::Known,
            clutter_density: 0.0,
        }
    }
}

/// Camera geometry and the detector model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sensor {
    /// tan(θ/2): footprint half-width per metre of altitude along x.
    pub tan_half_x: f64,
    /// tan(φ/2): footprint half-height per metre of altitude along y.
    pub tan_half_y: f64,
    pub alpha1: f64,
    pub alpha2: f64,
    pub p_min: f64,
    pub zeta: f64,
}

impl Sensor {
    pub fn new(camera: &CameraConfig, detection: &DetectionConfig) -> Sensor {
        Sensor {
            tan_half_x: (camera.fov_x_deg.to_radians() / 2.0).tan(),
            tan_half_y: (camera.fov_y_deg.to_radians() / 2.0).tan(),
            alpha1: detection.alpha1,
            alpha2: detection.alpha2,
            p_min: detection.p_min,
            zeta: detection.zeta,
        }
    }

    /// Footprint half-extents `(l_x, l_y)` at altitude `z`.
    #[inline]
    pub fn half_extent(&self, z: f64) -> (f64, f64) {
        (z * self.tan_half_x, z * self.tan_half_y)
    }

    /// Whether ground point `target` lies in the footprint of a camera at `(x, y, z)`.
    #[inline]
    pub fn in_view(&self, camera: [f64; 3], target: [f64; 2]) -> bool {
        let (lx, ly) = self.half_extent(camera[2]);
        (target[0] - camera[0]).abs() <= lx && (target[1] - camera[1]).abs() <= ly
    }

    /// Detection probability p(z).
    #[inline]
    pub fn p_detect(&self, z: f64) -> f64 {
        if z <= self.alpha1 {
            1.0
        } else if z >= self.alpha2 {
            self.p_min
        } else {
            let beta1 = (self.p_min - 1.0) / (self.alpha2 - self.alpha1);
            let beta2 = 1.0 - beta1 * self.alpha1;
            beta1 * z + beta2
        }
    }

    /// Measurement noise standard deviation σ(z) = ζ·z/p(z) (m).
    #[inline]
    pub fn sigma(&self, z: f64) -> f64 {
        self.zeta * z / self.p_detect(z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sensor() -> Sensor {
        Sensor::new(&CameraConfig::default(), &DetectionConfig::default())
    }

    #[test]
    fn footprint_bounds_at_25_m() {
        let s = sensor();
        let (lx, ly) = s.half_extent(25.0);
        // 25·tan 15° and 25·tan 10°.
        assert!((lx - 6.698_729_810_778_067).abs() < 1e-12);
        assert!((ly - 4.408_174_517_711_624).abs() < 1e-12);
        assert!(s.in_view([0.0, 0.0, 25.0], [6.69, -4.40]));
        assert!(!s.in_view([0.0, 0.0, 25.0], [6.70, 0.0]));
        assert!(!s.in_view([0.0, 0.0, 25.0], [0.0, 4.41]));
    }

    #[test]
    fn detection_probability_at_and_between_breakpoints() {
        let s = sensor();
        assert_eq!(s.p_detect(5.0), 1.0);
        assert_eq!(s.p_detect(10.0), 1.0);
        assert!((s.p_detect(100.0) - 0.25).abs() < 1e-15);
        assert_eq!(s.p_detect(150.0), 0.25);
        // Halfway: (1 + 0.25)/2.
        assert!((s.p_detect(55.0) - 0.625).abs() < 1e-12);
        // 25 m: 1 − 0.75·15/90 = 0.875; σ = 0.005·25/0.875.
        assert!((s.p_detect(25.0) - 0.875).abs() < 1e-12);
        assert!((s.sigma(25.0) - 0.142_857_142_857_142_85).abs() < 1e-12);
    }
}
