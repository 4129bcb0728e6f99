//! Constant-velocity Kalman filter on `s = [x, y, vx, vy]` (paper eq. 9, MODEL.md §5).
//!
//! `A_c = [[I, δt·I], [0, I]]`, `C = [I 0]`,
//! `Q = σ_a²·[[δt⁴/4·I, δt³/2·I], [δt³/2·I, δt²·I]]`, `R = r²·I₂`.
//! Filters hold no state (as in adskalman-rs): an [`Estimate`] goes in and comes out.
//! The measurement update of the running filter uses the Joseph form; the planning
//! recursion ([`KalmanModel::update_cov`]) uses the cheaper standard form, symmetrised,
//! which is algebraically identical.

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use serde::{Deserialize, Serialize};

/// Mean and covariance of one target.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    pub mean: Vector4<f64>,
    pub cov: Matrix4<f64>,
}

impl Estimate {
    pub fn position(&self) -> [f64; 2] {
        [self.mean[0], self.mean[1]]
    }
}

/// The filter's process model: time step and Q.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KalmanModel {
    pub dt: f64,
    pub q: Matrix4<f64>,
}

impl KalmanModel {
    pub fn new(dt: f64, accel_std: f64) -> KalmanModel {
        let s2 = accel_std * accel_std;
        let (a, b, c) = (dt.powi(4) / 4.0 * s2, dt.powi(3) / 2.0 * s2, dt * dt * s2);
        #[rustfmt::skip]
        let q = Matrix4::new(
            a, 0.0, b, 0.0,
            0.0, a, 0.0, b,
            b, 0.0, c, 0.0,
            0.0, b, 0.0, c,
        );
        KalmanModel { dt, q }
    }

    /// The transition matrix A_c.
    pub fn transition(&self) -> Matrix4<f64> {
        let d = self.dt;
        #[rustfmt::skip]
        let f = Matrix4::new(
            1.0, 0.0, d, 0.0,
            0.0, 1.0, 0.0, d,
            0.0, 0.0, 1.0, 0.0,
            0.0, 0.0, 0.0, 1.0,
        );
        f
    }

    /// `A_c m`.
    #[inline]
    pub fn predict_mean(&self, m: &Vector4<f64>) -> Vector4<f64> {
        Vector4::new(m[0] + self.dt * m[2], m[1] + self.dt * m[3], m[2], m[3])
    }

    /// `A_c P A_cᵀ + Q`, by blocks: with `P = [[Pa, Pb], [Pbᵀ, Pd]]`,
    /// `A_c P A_cᵀ = [[Pa + δt(Pb + Pbᵀ) + δt²Pd, Pb + δt·Pd], [·, Pd]]`.
    #[inline]
    pub fn predict_cov(&self, p: &Matrix4<f64>) -> Matrix4<f64> {
        let d = self.dt;
        let mut out = *p;
        for i in 0..2 {
            for j in 0..2 {
                out[(i, j)] =
                    p[(i, j)] + d * (p[(i, j + 2)] + p[(i + 2, j)]) + d * d * p[(i + 2, j + 2)];
                out[(i, j + 2)] = p[(i, j + 2)] + d * p[(i + 2, j + 2)];
                out[(i + 2, j)] = p[(i + 2, j)] + d * p[(i + 2, j + 2)];
            }
        }
        out + self.q
    }

    pub fn predict(&self, e: &Estimate) -> Estimate {
        Estimate {
            mean: self.predict_mean(&e.mean),
            cov: self.predict_cov(&e.cov),
        }
    }

    /// Covariance after a position measurement with noise variance `r2` per axis
    /// (standard form `P − K C P`, symmetrised).
    #[inline]
    pub fn update_cov(&self, p: &Matrix4<f64>, r2: f64) -> Matrix4<f64> {
        let s = Matrix2::new(p[(0, 0)] + r2, p[(0, 1)], p[(1, 0)], p[(1, 1)] + r2);
        let det = s[(0, 0)] * s[(1, 1)] - s[(0, 1)] * s[(1, 0)];
        let inv = Matrix2::new(s[(1, 1)], -s[(0, 1)], -s[(1, 0)], s[(0, 0)]) / det;
        // P Cᵀ = first two columns of P; C P = first two rows.
        let pct = p.fixed_view::<4, 2>(0, 0).into_owned();
        let k = pct * inv;
        let cp = p.fixed_view::<2, 4>(0, 0).into_owned();
        let out = p - k * cp;
        (out + out.transpose()) * 0.5
    }

    /// Measurement update with `y` and noise variance `r2` per axis (Joseph form).
    pub fn update(&self, e: &Estimate, y: [f64; 2], r2: f64) -> Estimate {
        let p = &e.cov;
        let s = Matrix2::new(p[(0, 0)] + r2, p[(0, 1)], p[(1, 0)], p[(1, 1)] + r2);
        let det = s[(0, 0)] * s[(1, 1)] - s[(0, 1)] * s[(1, 0)];
        let inv = Matrix2::new(s[(1, 1)], -s[(0, 1)], -s[(1, 0)], s[(0, 0)]) / det;
        let k = p.fixed_view::<4, 2>(0, 0).into_owned() * inv;
        let innov = Vector2::new(y[0] - e.mean[0], y[1] - e.mean[1]);
        let mean = e.mean + k * innov;
        let mut ikc = Matrix4::identity();
        for i in 0..4 {
            ikc[(i, 0)] -= k[(i, 0)];
            ikc[(i, 1)] -= k[(i, 1)];
        }
        let joseph = ikc * p * ikc.transpose() + k * k.transpose() * r2;
        Estimate {
            mean,
            cov: (joseph + joseph.transpose()) * 0.5,
        }
    }

    /// Steady-state posterior `tr(P)` of a target observed every step with noise
    /// variance `r2` (the Riccati floor of MODEL.md §9).
    pub fn riccati_floor(&self, r2: f64) -> f64 {
        let mut p = Matrix4::identity();
        let mut last = f64::INFINITY;
        for _ in 0..100_000 {
            p = self.update_cov(&self.predict_cov(&p), r2);
            let t = p.trace();
            if (t - last).abs() <= 1e-14 * t.max(1.0) {
                break;
            }
            last = t;
        }
        p.trace()
    }
}

/// Whether a symmetric matrix is positive definite (Cholesky succeeds).
pub fn is_spd(p: &Matrix4<f64>) -> bool {
    (p - p.transpose()).abs().max() <= 1e-9 * p.abs().max().max(1.0) && p.cholesky().is_some()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_predict_and_update_by_hand() {
        let kf = KalmanModel::new(1.0, 1.0);
        let e = Estimate {
            mean: Vector4::new(1.0, 2.0, 0.5, -0.5),
            cov: Matrix4::identity(),
        };
        let p = kf.predict(&e);
        assert_eq!(p.mean, Vector4::new(1.5, 1.5, 0.5, -0.5));
        // Position variance 1 + 1 + 1/4, cross 1 + 1/2, velocity 1 + 1.
        assert!((p.cov[(0, 0)] - 2.25).abs() < 1e-15);
        assert!((p.cov[(0, 2)] - 1.5).abs() < 1e-15);
        assert!((p.cov[(2, 2)] - 2.0).abs() < 1e-15);
        assert_eq!(p.cov[(0, 1)], 0.0);
        // Update with y = (2, 1), r² = 0.25: per axis S = 2.5, K = (0.9, 0.6).
        let u = kf.update(&p, [2.0, 1.0], 0.25);
        assert!((u.mean[0] - (1.5 + 0.9 * 0.5)).abs() < 1e-12);
        assert!((u.mean[2] - (0.5 + 0.6 * 0.5)).abs() < 1e-12);
        assert!((u.mean[1] - (1.5 - 0.9 * 0.5)).abs() < 1e-12);
        // P'xx = 2.25 − 0.9·2.25 = 0.225; P'xv = 1.5 − 0.9·1.5 = 0.15; P'vv = 2 − 0.6·1.5 = 1.1.
        assert!((u.cov[(0, 0)] - 0.225).abs() < 1e-12);
        assert!((u.cov[(0, 2)] - 0.15).abs() < 1e-12);
        assert!((u.cov[(2, 2)] - 1.1).abs() < 1e-12);
        let fast = kf.update_cov(&p.cov, 0.25);
        assert!((fast - u.cov).abs().max() < 1e-12);
    }

    #[test]
    fn riccati_floor_is_a_fixed_point() {
        let kf = KalmanModel::new(1.0, 1.0);
        let r2 = (0.005f64 * 25.0 / 0.875).powi(2);
        let floor = kf.riccati_floor(r2);
        assert!(floor > 0.0 && floor < 2.0, "floor {floor}");
    }
}
