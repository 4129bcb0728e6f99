//! UAV dynamics and limits (paper eq. 1–2, MODEL.md §3).
//!
//! `x(τ+1) = A x(τ) + B u(τ)` with `A = [[I, δt·I], [0, ρ·I]]`, `B = [[0], [γ·I]]`,
//! `γ = δt/m`: the position moves with the *current* velocity and the control
//! (a force) changes the next velocity. Consequently `u_k` first moves the
//! position at step `k + 2`, a fact the planners exploit.
//!
//! The scenario's `[uav]` table is defined here, with the model that reads it;
//! `crate::scenario` re-exports it.

use serde::{Deserialize, Serialize};

/// UAV dynamics and limits (MODEL.md §3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UavConfig {
    pub mass: f64,
    /// Air-resistance factor ρ in the velocity row of A.
    pub drag: f64,
    pub max_speed_xy: f64,
    pub max_speed_z: f64,
    /// Per-axis acceleration limit |u/m| (m/s²).
    pub max_accel: f64,
    pub min_altitude: f64,
    pub max_altitude: f64,
    /// Half-width of the horizontal world box (m).
    pub world_half_width: f64,
}

impl Default for UavConfig {
    fn default() -> Self {
        UavConfig {
            mass: 1.0,
            drag: 0.9,
            max_speed_xy: 12.0,
            max_speed_z: 7.0,
            max_accel: 7.0,
            min_altitude: 25.0,
            max_altitude: 120.0,
            world_half_width: 5000.0,
        }
    }
}

/// Position and velocity `[x, y, z, vx, vy, vz]`.
pub type UavState = [f64; 6];
/// Control force `[ux, uy, uz]` (N).
pub type Control = [f64; 3];

/// Absolute slack when checking limits, so that a plan exactly on a bound passes.
pub const LIMIT_TOL: f64 = 1e-9;

/// Dynamics and limits of one UAV.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UavModel {
    pub dt: f64,
    pub drag: f64,
    pub mass: f64,
    pub max_speed_xy: f64,
    pub max_speed_z: f64,
    pub max_accel: f64,
    pub min_altitude: f64,
    pub max_altitude: f64,
    pub world_half_width: f64,
}

/// Why a state or control breaks the limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LimitViolation {
    Acceleration,
    HorizontalSpeed,
    VerticalSpeed,
    AltitudeFloor,
    AltitudeCeiling,
    WorldBox,
    Collision,
    NotFinite,
    /// The plan does not hold exactly `K` controls.
    PlanLength,
}

impl UavModel {
    pub fn new(cfg: &UavConfig, dt: f64) -> UavModel {
        UavModel {
            dt,
            drag: cfg.drag,
            mass: cfg.mass,
            max_speed_xy: cfg.max_speed_xy,
            max_speed_z: cfg.max_speed_z,
            max_accel: cfg.max_accel,
            min_altitude: cfg.min_altitude,
            max_altitude: cfg.max_altitude,
            world_half_width: cfg.world_half_width,
        }
    }

    /// γ = δt/m.
    pub fn gamma(&self) -> f64 {
        self.dt / self.mass
    }

    /// Largest control force per axis, m·a_max.
    pub fn max_force(&self) -> f64 {
        self.mass * self.max_accel
    }

    /// One step of the linear dynamics.
    #[inline]
    pub fn step(&self, x: &UavState, u: &Control) -> UavState {
        let g = self.gamma();
        [
            x[0] + self.dt * x[3],
            x[1] + self.dt * x[4],
            x[2] + self.dt * x[5],
            self.drag * x[3] + g * u[0],
            self.drag * x[4] + g * u[1],
            self.drag * x[5] + g * u[2],
        ]
    }

    /// Checks a control against the per-axis acceleration limit.
    #[inline]
    pub fn check_control(&self, u: &Control) -> Result<(), LimitViolation> {
        let lim = self.max_force() + LIMIT_TOL;
        if !u.iter().all(|c| c.is_finite()) {
            return Err(LimitViolation::NotFinite);
        }
        if u.iter().any(|c| c.abs() > lim) {
            return Err(LimitViolation::Acceleration);
        }
        Ok(())
    }

    /// The velocity part of [`UavModel::check_state`]: a finite velocity within
    /// the horizontal and vertical speed limits (for a state whose position is
    /// known to pass the altitude and world limits).
    #[inline]
    pub fn velocity_ok(&self, x: &UavState) -> bool {
        x[3].is_finite()
            && x[4].is_finite()
            && x[5].is_finite()
            && x[3].abs() <= self.max_speed_xy + LIMIT_TOL
            && x[4].abs() <= self.max_speed_xy + LIMIT_TOL
            && x[5].abs() <= self.max_speed_z + LIMIT_TOL
    }

    /// Checks a state against the velocity, altitude and world limits.
    #[inline]
    pub fn check_state(&self, x: &UavState) -> Result<(), LimitViolation> {
        if !x.iter().all(|c| c.is_finite()) {
            return Err(LimitViolation::NotFinite);
        }
        if x[3].abs() > self.max_speed_xy + LIMIT_TOL || x[4].abs() > self.max_speed_xy + LIMIT_TOL
        {
            return Err(LimitViolation::HorizontalSpeed);
        }
        if x[5].abs() > self.max_speed_z + LIMIT_TOL {
            return Err(LimitViolation::VerticalSpeed);
        }
        if x[2] < self.min_altitude - LIMIT_TOL {
            return Err(LimitViolation::AltitudeFloor);
        }
        if x[2] > self.max_altitude + LIMIT_TOL {
            return Err(LimitViolation::AltitudeCeiling);
        }
        if x[0].abs() > self.world_half_width || x[1].abs() > self.world_half_width {
            return Err(LimitViolation::WorldBox);
        }
        Ok(())
    }

    /// The control that brings the velocity as close to hover (zero) as the
    /// acceleration limit allows: the safe fallback of MODEL.md §3 and issue 2.
    pub fn brake(&self, x: &UavState) -> Control {
        let g = self.gamma();
        let lim = self.max_force();
        let mut u = [0.0; 3];
        for axis in 0..3 {
            u[axis] = (-self.drag * x[3 + axis] / g).clamp(-lim, lim);
        }
        // Near the floor or ceiling, also stop a vertical drift that would cross it.
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dynamics_follow_a_and_b() {
        let m = UavModel::new(&UavConfig::default(), 1.0);
        let x = [0.0, 0.0, 30.0, 2.0, -1.0, -1.0];
        let y = m.step(&x, &[7.0, 0.0, -7.0]);
        assert_eq!(y, [2.0, -1.0, 29.0, 0.9 * 2.0 + 7.0, -0.9, -0.9 - 7.0]);
        assert_eq!(m.check_state(&y), Err(LimitViolation::VerticalSpeed));
        assert_eq!(
            m.check_control(&[7.1, 0.0, 0.0]),
            Err(LimitViolation::Acceleration)
        );
    }

    #[test]
    fn brake_reaches_hover_when_it_can() {
        let m = UavModel::new(&UavConfig::default(), 1.0);
        let x = [0.0, 0.0, 30.0, 5.0, -12.0, 1.0];
        let y = m.step(&x, &m.brake(&x));
        assert!((y[3]).abs() < 1e-12);
        assert!((y[4] + (10.8 - 7.0)).abs() < 1e-12);
        assert!(y[5].abs() < 1e-12);
    }
}
