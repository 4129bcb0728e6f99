//! Seeded random scans for the independent checks of the data association
//! (`src/estimate/association.rs`): `tests/association_reference.rs` (a
//! brute-force reference) and `examples/jpda-cases.rs` (the cases Stone
//! Soup's JPDA reads, `scripts/jpda-stonesoup.py`) draw the same cases.
//!
//! A case is 2–5 tracks with means in a 40 m square (so that their gates
//! overlap), position variances of 1–25 m² (the position block diagonal, as
//! every filter of the project keeps it) and random velocity blocks and
//! position–velocity correlations; 0–6 detections, each near a track (its
//! castaway's) or a false alarm in the square; σ, p(z), P_G and λ at random
//! (λ = 0 in one case in ten: the weights then use the clutter floor).

use castaway::estimate::association::{Measurement, Scan};
use castaway::estimate::kalman::Estimate;
use nalgebra::{Matrix4, Vector4};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The half extents of a footprint that holds every track's whole mass, so
/// that `P_D,t = p(z)` for every track.
pub const HUGE: f64 = 1e6;

/// One scan and the tracks it is associated with.
#[derive(Debug, Clone)]
pub struct Case {
    pub tracks: Vec<Estimate>,
    pub camera: [f64; 3],
    pub half: (f64, f64),
    pub p_detect: f64,
    pub sigma: f64,
    pub measurements: Vec<Measurement>,
    pub gate_probability: f64,
    pub clutter_density: f64,
    /// The castaway each track is on (`owners` of `associate`).
    pub owners: Vec<usize>,
}

impl Case {
    pub fn scan(&self) -> Scan<'_> {
        Scan {
            camera: self.camera,
            half: self.half,
            p_detect: self.p_detect,
            sigma: self.sigma,
            measurements: &self.measurements,
        }
    }
}

/// A random covariance on `[x, y, vx, vy]` with a diagonal position block.
fn covariance(rng: &mut ChaCha8Rng) -> Matrix4<f64> {
    loop {
        let pxx: f64 = rng.random_range(1.0..25.0);
        let pyy = rng.random_range(1.0..25.0);
        let vxx = rng.random_range(0.1..4.0);
        let vyy = rng.random_range(0.1..4.0);
        let mut p: Matrix4<f64> = Matrix4::from_diagonal(&Vector4::new(pxx, pyy, vxx, vyy));
        let mut set = |i: usize, j: usize, r: f64| {
            let v = r * (p[(i, i)] * p[(j, j)]).sqrt();
            p[(i, j)] = v;
            p[(j, i)] = v;
        };
        set(0, 2, rng.random_range(-0.8..0.8));
        set(1, 3, rng.random_range(-0.8..0.8));
        set(0, 3, rng.random_range(-0.3..0.3));
        set(1, 2, rng.random_range(-0.3..0.3));
        set(2, 3, rng.random_range(-0.3..0.3));
        if p.cholesky().is_some() {
            return p;
        }
    }
}

/// A standard normal draw (Box–Muller).
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u: f64 = rng.random_range(f64::EPSILON..1.0);
    let v: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
}

/// Case `seed`; `huge_footprint` makes `P_D,t = p(z)` for every track,
/// else half the cases have a footprint of 5–40 m half extents over the
/// tracks (so `P_D,t` differs between tracks).
pub fn case(seed: u64, huge_footprint: bool) -> Case {
    let mut rng = ChaCha8Rng::seed_from_u64(0xa550_c1a7_e000 + seed);
    let n_tracks = rng.random_range(2..=5usize);
    let tracks: Vec<Estimate> = (0..n_tracks)
        .map(|_| Estimate {
            mean: Vector4::new(
                rng.random_range(0.0..40.0),
                rng.random_range(0.0..40.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
            ),
            cov: covariance(&mut rng),
        })
        .collect();
    let mut owners: Vec<usize> = (0..n_tracks).collect();
    for i in (1..n_tracks).rev() {
        owners.swap(i, rng.random_range(0..=i));
    }
    let sigma = rng.random_range(0.5..4.0);
    let n_meas = rng.random_range(0..=6usize);
    let measurements = (0..n_meas)
        .map(|_| {
            if rng.random_bool(0.7) {
                let t = rng.random_range(0..n_tracks);
                let (m, p) = (&tracks[t].mean, &tracks[t].cov);
                let sx = (p[(0, 0)] + sigma * sigma).sqrt();
                let sy = (p[(1, 1)] + sigma * sigma).sqrt();
                Measurement {
                    y: [m[0] + sx * normal(&mut rng), m[1] + sy * normal(&mut rng)],
                    origin: Some(owners[t]),
                }
            } else {
                Measurement {
                    y: [rng.random_range(-5.0..45.0), rng.random_range(-5.0..45.0)],
                    origin: None,
                }
            }
        })
        .collect();
    let clutter_density = if rng.random_bool(0.1) {
        0.0
    } else {
        10f64.powf(rng.random_range(-4.0..-1.0))
    };
    let finite = !huge_footprint && rng.random_bool(0.5);
    let (camera, half) = if finite {
        (
            [
                rng.random_range(10.0..30.0),
                rng.random_range(10.0..30.0),
                50.0,
            ],
            (rng.random_range(5.0..40.0), rng.random_range(5.0..40.0)),
        )
    } else {
        ([20.0, 20.0, 50.0], (HUGE, HUGE))
    };
    Case {
        tracks,
        camera,
        half,
        p_detect: rng.random_range(0.5..0.99),
        sigma,
        measurements,
        gate_probability: rng.random_range(0.8..0.999),
        clutter_density,
        owners,
    }
}
