//! Target state estimation: one Kalman filter per castaway (paper eq. 6, 9) and
//! fusion across agents by covariance intersection (paper eq. 7) or a
//! centralized sequential update (MODEL.md §5).

pub mod fusion;
pub mod kalman;
