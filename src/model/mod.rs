//! The physical models: castaway drift (paper §II-E), UAV dynamics (§II-B) and
//! the camera with its altitude-dependent detection and noise (§II-C, §II-D).

pub mod camera;
pub mod drift;
pub mod forecast;
pub mod gaussian;
pub mod uav;
