//! Data association of anonymous detections in one drone's tracker
//! (`detection.identity = "unknown"`, `estimator.association`).
//!
//! The paper assumes the drones "can differentiate between targets". Without
//! identities a drone's scan is a set of points in its footprint: the
//! castaways it detected and the clutter's false alarms (`crate::sim::phases`).
//! Its tracker holds one track per castaway (the predicted fused estimates)
//! and decides, for each track, which of the points updates it:
//!
//! - **Gating.** Detection `y` is in track `t`'s gate when the squared
//!   Mahalanobis distance of its innovation `ν = y − C m_t`, with
//!   `S_t = C P_t Cᵀ + σ(z)² I₂`, is at most `g² = −2 ln(1 − P_G)` (the
//!   chi-square quantile of 2 degrees of freedom at the gate probability
//!   P_G, `estimator.gate_probability`).
//! - **Weights** (Bar-Shalom and Li, *Estimation and Tracking*, 1993, §6.4;
//!   Poisson clutter of density λ, `detection.clutter_density`): a gated
//!   detection `m` is track `t`'s with weight `w_tm = P_D,t·N(ν; 0, S_t)/λ`,
//!   none is with weight `w_t0 = 1 − P_D,t·P_G`. `P_D,t = p(z)·M_t` is the
//!   probability that the drone detects the target: the detection
//!   probability at its altitude times the mass `M_t` of the track's position
//!   Gaussian inside the footprint, as the negative information and the
//!   `expected` visibility use it. With λ = 0 (anonymous detections, no
//!   clutter) the weights use λ = [`CLUTTER_FLOOR`], so a detection no track
//!   explains well still has a hypothesis.
//! - **Methods.** `nn`: each track in index order takes the nearest gated
//!   detection (least Mahalanobis distance) not yet taken. `gnn`: the joint
//!   assignment of detections to tracks, a track allowed to take none, of
//!   least total cost `−ln w` ([`super::assign`], exact). `pda`: each track
//!   alone mixes the updates with each gated detection and "none is mine"
//!   with `β_tm = w_tm / (w_t0 + Σ_m w_tm)`. `jpda`: the tracks that share
//!   gated detections form clusters; every joint hypothesis of a cluster
//!   (each track takes one gated detection or none, no detection taken
//!   twice) has weight `Π_t w_t·`, and `β_tm` is the normalised sum over the
//!   hypotheses that give `m` to `t` (exact enumeration). A cluster whose
//!   hypotheses exceed `estimator.max_hypotheses` falls back to `pda` for
//!   its tracks, and the fallback is counted.
//! - **Updates.** A track with an NN/GNN detection takes the Kalman update
//!   with it. A PDA/JPDA track takes the Gaussian with the moments of the
//!   mixture `β_t0·N(e_0) + Σ_m β_tm·N(update with m)`, where `e_0` is the
//!   prior or, with `estimator.negative_information`, the prior after a
//!   missed detection (the known-identity model's miss, so the two models
//!   agree when no detection is gated). A track with no gated detection (or
//!   none taken) is *unseen*: the fusion treats it as a drone that did not
//!   see the target, as with known identities.
//!
//! The detections carry their true origin, which the associator never reads:
//! it only feeds the share of update weight given to a wrong detection
//! ([`AssociationStats`]), a metric of the run: a detection is wrong for a
//! track when it is a false alarm or comes from another castaway than the
//! one the track is on (CLEAR MOT's matching, [`crate::mot`]; after an
//! identity switch the track is on its new castaway, and the switch is
//! counted once, as a switch).

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};

use super::assign::{min_cost_assignment, FORBIDDEN};
use super::kalman::{missed_detection, Estimate, KalmanModel};
use super::Association;
use crate::model::gaussian::{interval_mass, rect_mass};

/// The clutter density the weights use when `clutter_density` is 0 (per m²).
pub const CLUTTER_FLOOR: f64 = 1e-9;

/// One detection of a scan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Measured position (m).
    pub y: [f64; 2],
    /// The castaway it came from; `None` for a false alarm. Never read by the
    /// associator (metrics only).
    pub origin: Option<usize>,
}

/// One drone's scan at one step.
#[derive(Debug, Clone, Copy)]
pub struct Scan<'a> {
    /// The camera position `(x, y, z)`.
    pub camera: [f64; 3],
    /// Footprint half extents `(l_x, l_y)`.
    pub half: (f64, f64),
    /// Detection probability p(z) at the camera's altitude.
    pub p_detect: f64,
    /// Measurement noise σ(z) of every detection of the scan.
    pub sigma: f64,
    pub measurements: &'a [Measurement],
}

/// The association settings of a mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssociationSettings {
    pub method: Association,
    /// P_G.
    pub gate_probability: f64,
    /// λ (false alarms per m² per frame).
    pub clutter_density: f64,
    /// JPDA's cap on a cluster's joint hypotheses.
    pub max_hypotheses: u64,
    /// Whether "none is mine" uses the missed-detection update.
    pub negative_information: bool,
}

impl AssociationSettings {
    /// The gate `g² = −2 ln(1 − P_G)`.
    pub fn gate(&self) -> f64 {
        -2.0 * (1.0 - self.gate_probability).ln()
    }
}

/// Counters of one or more scans' association.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AssociationStats {
    /// Track updates: tracks of a scan given some detection weight.
    pub updates: u64,
    /// Their detection weight `Σ_m β_tm` (1 per NN/GNN update).
    pub update_weight: f64,
    /// The part of it on detections of another castaway or on false alarms.
    pub wrong_weight: f64,
    /// JPDA clusters enumerated, their joint hypotheses, and the clusters
    /// that exceeded the cap and fell back to PDA.
    pub clusters: u64,
    pub hypotheses: u64,
    pub fallbacks: u64,
}

impl AssociationStats {
    pub fn add(&mut self, o: &AssociationStats) {
        self.updates += o.updates;
        self.update_weight += o.update_weight;
        self.wrong_weight += o.wrong_weight;
        self.clusters += o.clusters;
        self.hypotheses += o.hypotheses;
        self.fallbacks += o.fallbacks;
    }
}

/// The outcome of one scan: per track its new local estimate (`None`:
/// unseen), and the counters.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanOutcome {
    pub tracks: Vec<Option<Estimate>>,
    pub stats: AssociationStats,
    /// Per track, IPDA's existence evidence of the scan,
    /// `δ_t = P_D,t·P_G − Σ_m w_tm` ([`crate::estimate::recovery`]).
    pub existence_evidence: Vec<f64>,
    /// The detections in no track's gate (indices into the scan, ascending).
    pub unexplained: Vec<usize>,
}

/// Per track, its detections' weights `β_tm` as (detection index, β).
pub type TrackWeights = Vec<Vec<(usize, f64)>>;

/// A gated (track, detection) pair with its weight `w_tm` and distance d².
#[derive(Debug, Clone, Copy)]
struct Edge {
    track: usize,
    meas: usize,
    weight: f64,
    d2: f64,
}

/// The gated pairs of a scan and each track's miss weight `w_t0`.
struct Gated {
    edges: Vec<Edge>,
    miss: Vec<f64>,
}

/// Associates one scan with the tracks `tracks` and updates them.
/// `owners[t]` is the castaway track `t` is on (for the wrong-association
/// share only: [`crate::mot::IdentityTracker::owners`]).
pub fn associate(
    tracks: &[Estimate],
    scan: &Scan,
    kalman: &KalmanModel,
    settings: &AssociationSettings,
    owners: &[usize],
) -> ScanOutcome {
    let r2 = scan.sigma * scan.sigma;
    let mut stats = AssociationStats::default();
    let gated = gate(tracks, scan, settings);
    let betas = weights_of(tracks.len(), scan, &gated, settings, &mut stats);
    let mut existence_evidence: Vec<f64> = gated.miss.iter().map(|w0| 1.0 - w0).collect();
    let mut explained = vec![false; scan.measurements.len()];
    for e in &gated.edges {
        existence_evidence[e.track] -= e.weight;
        explained[e.meas] = true;
    }
    let unexplained = (0..explained.len()).filter(|&m| !explained[m]).collect();
    let out = betas
        .iter()
        .enumerate()
        .map(|(t, weights)| {
            let total: f64 = weights.iter().map(|&(_, b)| b).sum();
            if weights.is_empty() || total <= 0.0 {
                return None;
            }
            stats.updates += 1;
            stats.update_weight += total;
            stats.wrong_weight += weights
                .iter()
                .filter(|&&(m, _)| scan.measurements[m].origin != owners.get(t).copied())
                .map(|&(_, b)| b)
                .sum::<f64>();
            Some(mixture_update(
                &tracks[t], weights, total, scan, kalman, r2, settings,
            ))
        })
        .collect();
    ScanOutcome {
        tracks: out,
        stats,
        existence_evidence,
        unexplained,
    }
}

/// Per track, the weights `β_tm` of its detections (indices into
/// `scan.measurements`, ascending; 1 for the detection NN/GNN gives it,
/// none for a track with none); "none is mine" has the rest. JPDA's
/// cluster counters are added to `stats`.
pub fn association_weights(
    tracks: &[Estimate],
    scan: &Scan,
    settings: &AssociationSettings,
    stats: &mut AssociationStats,
) -> TrackWeights {
    let gated = gate(tracks, scan, settings);
    weights_of(tracks.len(), scan, &gated, settings, stats)
}

/// The weights of [`association_weights`] from the gated pairs.
fn weights_of(
    n_tracks: usize,
    scan: &Scan,
    gated: &Gated,
    settings: &AssociationSettings,
    stats: &mut AssociationStats,
) -> TrackWeights {
    match settings.method {
        Association::Nn => nearest_neighbour(n_tracks, gated),
        Association::Gnn => global_nearest_neighbour(n_tracks, scan, gated),
        Association::Pda => pda(n_tracks, gated),
        Association::Jpda => jpda(n_tracks, scan, gated, settings, stats),
    }
}

/// `P_D,t = p(z)·M_t`: the drone's probability of detecting the track's target.
fn detection_probability(track: &Estimate, scan: &Scan) -> f64 {
    let p = &track.cov;
    let (dx, dy) = (
        track.mean[0] - scan.camera[0],
        track.mean[1] - scan.camera[1],
    );
    let (sx, sy) = (p[(0, 0)].max(0.0).sqrt(), p[(1, 1)].max(0.0).sqrt());
    let (lx, ly) = scan.half;
    let mass = if p[(0, 1)] == 0.0 {
        interval_mass(dx, lx, sx) * interval_mass(dy, ly, sy)
    } else {
        rect_mass(dx, dy, lx, ly, sx, sy, p[(0, 1)])
    };
    (scan.p_detect * mass).clamp(0.0, 1.0)
}

/// The gate, the weights `w_tm` of the gated pairs and the miss weights.
fn gate(tracks: &[Estimate], scan: &Scan, settings: &AssociationSettings) -> Gated {
    let g2 = settings.gate();
    let lambda = settings.clutter_density.max(CLUTTER_FLOOR);
    let r2 = scan.sigma * scan.sigma;
    let mut edges = Vec::new();
    let mut miss = Vec::with_capacity(tracks.len());
    for (t, track) in tracks.iter().enumerate() {
        let pd = detection_probability(track, scan);
        miss.push(1.0 - pd * settings.gate_probability);
        if pd <= 0.0 || scan.measurements.is_empty() {
            continue;
        }
        let p = &track.cov;
        let s = Matrix2::new(p[(0, 0)] + r2, p[(0, 1)], p[(1, 0)], p[(1, 1)] + r2);
        let det = s[(0, 0)] * s[(1, 1)] - s[(0, 1)] * s[(1, 0)];
        if !(det > 0.0 && det.is_finite()) {
            continue;
        }
        let inv = Matrix2::new(s[(1, 1)], -s[(0, 1)], -s[(1, 0)], s[(0, 0)]) / det;
        let norm = pd / (2.0 * std::f64::consts::PI * det.sqrt() * lambda);
        for (m, meas) in scan.measurements.iter().enumerate() {
            let nu = Vector2::new(meas.y[0] - track.mean[0], meas.y[1] - track.mean[1]);
            let d2 = (nu.transpose() * inv * nu)[(0, 0)];
            if d2 <= g2 {
                let weight = norm * (-0.5 * d2).exp();
                if weight > 0.0 && weight.is_finite() {
                    edges.push(Edge {
                        track: t,
                        meas: m,
                        weight,
                        d2,
                    });
                }
            }
        }
    }
    Gated { edges, miss }
}

/// `nn`: tracks in index order, each the nearest gated detection not taken.
fn nearest_neighbour(n_tracks: usize, gated: &Gated) -> TrackWeights {
    let mut taken: Vec<usize> = Vec::new();
    let mut out = vec![Vec::new(); n_tracks];
    for (t, slot) in out.iter_mut().enumerate() {
        let best = gated
            .edges
            .iter()
            .filter(|e| e.track == t && !taken.contains(&e.meas))
            .min_by(|a, b| a.d2.total_cmp(&b.d2));
        if let Some(e) = best {
            taken.push(e.meas);
            slot.push((e.meas, 1.0));
        }
    }
    out
}

/// The clusters of tracks linked by shared gated detections: per cluster
/// its tracks (ascending) and its detections (ascending).
fn clusters(n_meas: usize, gated: &Gated) -> Vec<(Vec<usize>, Vec<usize>)> {
    // Union-find over tracks, joined through each detection's first track.
    let mut parent: Vec<usize> = (0..gated.miss.len()).collect();
    fn root(parent: &mut [usize], mut x: usize) -> usize {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    }
    let mut first_track = vec![usize::MAX; n_meas];
    for e in &gated.edges {
        if first_track[e.meas] == usize::MAX {
            first_track[e.meas] = e.track;
        } else {
            let (a, b) = (
                root(&mut parent, first_track[e.meas]),
                root(&mut parent, e.track),
            );
            parent[a.max(b)] = a.min(b);
        }
    }
    let mut by_root: std::collections::BTreeMap<usize, (Vec<usize>, Vec<usize>)> =
        std::collections::BTreeMap::new();
    let mut has_edge = vec![false; gated.miss.len()];
    for e in &gated.edges {
        has_edge[e.track] = true;
    }
    for t in (0..gated.miss.len()).filter(|&t| has_edge[t]) {
        let r = root(&mut parent, t);
        by_root.entry(r).or_default().0.push(t);
    }
    for (m, &t) in first_track.iter().enumerate() {
        if t != usize::MAX {
            let r = root(&mut parent, t);
            by_root.entry(r).or_default().1.push(m);
        }
    }
    by_root.into_values().collect()
}

/// `gnn`: per cluster, the assignment of least total `−ln w`.
fn global_nearest_neighbour(n_tracks: usize, scan: &Scan, gated: &Gated) -> TrackWeights {
    let mut out = vec![Vec::new(); n_tracks];
    for (ts, ms) in clusters(scan.measurements.len(), gated) {
        let (rows, cols) = (ts.len(), ms.len() + ts.len());
        let mut cost = vec![FORBIDDEN; rows * cols];
        for (r, &t) in ts.iter().enumerate() {
            cost[r * cols + ms.len() + r] = -gated.miss[t].ln();
        }
        for e in &gated.edges {
            if let (Ok(r), Ok(c)) = (ts.binary_search(&e.track), ms.binary_search(&e.meas)) {
                cost[r * cols + c] = -e.weight.ln();
            }
        }
        for (r, &c) in min_cost_assignment(&cost, rows, cols).iter().enumerate() {
            if c < ms.len() {
                out[ts[r]].push((ms[c], 1.0));
            }
        }
    }
    out
}

/// `pda`: each track alone.
fn pda(n_tracks: usize, gated: &Gated) -> TrackWeights {
    let mut out: TrackWeights = vec![Vec::new(); n_tracks];
    for e in &gated.edges {
        out[e.track].push((e.meas, e.weight));
    }
    for (t, weights) in out.iter_mut().enumerate() {
        let total = gated.miss[t] + weights.iter().map(|&(_, w)| w).sum::<f64>();
        for (_, w) in weights.iter_mut() {
            *w /= total;
        }
    }
    out
}

/// `jpda`: per cluster, the marginals of the exact joint hypotheses.
fn jpda(
    n_tracks: usize,
    scan: &Scan,
    gated: &Gated,
    settings: &AssociationSettings,
    stats: &mut AssociationStats,
) -> TrackWeights {
    let mut out = vec![Vec::new(); n_tracks];
    let single = pda(n_tracks, gated);
    for (ts, ms) in clusters(scan.measurements.len(), gated) {
        stats.clusters += 1;
        match enumerate_cluster(&ts, &ms, gated, settings.max_hypotheses) {
            Some((marginals, count)) => {
                stats.hypotheses += count;
                for (t, weights) in ts.iter().zip(marginals) {
                    out[*t] = weights;
                }
            }
            None => {
                stats.fallbacks += 1;
                for &t in &ts {
                    out[t] = single[t].clone();
                }
            }
        }
    }
    out
}

/// The options of one track of a cluster: "none" (`None`) and each gated
/// detection, with weights scaled by the track's largest (the marginals do
/// not change: every joint hypothesis holds one option per track).
type Options = Vec<(Option<usize>, f64)>;

fn track_options(ts: &[usize], ms: &[usize], gated: &Gated) -> Vec<Options> {
    ts.iter()
        .map(|&t| {
            let mut o: Options = vec![(None, gated.miss[t])];
            for e in gated.edges.iter().filter(|e| e.track == t) {
                if let Ok(c) = ms.binary_search(&e.meas) {
                    o.push((Some(c), e.weight));
                }
            }
            let top = o.iter().map(|&(_, w)| w).fold(0.0, f64::max);
            for (_, w) in o.iter_mut() {
                *w /= top;
            }
            o
        })
        .collect()
}

/// Every joint hypothesis of a cluster, depth first; `None` when there are
/// more than `cap` or their total weight vanishes.
fn enumerate_cluster(
    ts: &[usize],
    ms: &[usize],
    gated: &Gated,
    cap: u64,
) -> Option<(TrackWeights, u64)> {
    struct Walk<'a> {
        options: &'a [Options],
        used: Vec<bool>,
        choice: Vec<usize>,
        sums: Vec<Vec<f64>>,
        total: f64,
        count: u64,
        cap: u64,
    }
    impl Walk<'_> {
        fn go(&mut self, k: usize, weight: f64) -> bool {
            if k == self.options.len() {
                self.count += 1;
                if self.count > self.cap {
                    return false;
                }
                self.total += weight;
                for (t, &o) in self.choice.iter().enumerate() {
                    self.sums[t][o] += weight;
                }
                return true;
            }
            for o in 0..self.options[k].len() {
                let (m, w) = self.options[k][o];
                if let Some(c) = m {
                    if self.used[c] {
                        continue;
                    }
                    self.used[c] = true;
                }
                self.choice[k] = o;
                let ok = self.go(k + 1, weight * w);
                if let Some(c) = m {
                    self.used[c] = false;
                }
                if !ok {
                    return false;
                }
            }
            true
        }
    }
    let options = track_options(ts, ms, gated);
    let mut walk = Walk {
        sums: options.iter().map(|o| vec![0.0; o.len()]).collect(),
        options: &options,
        used: vec![false; ms.len()],
        choice: vec![0; ts.len()],
        total: 0.0,
        count: 0,
        cap,
    };
    if !(walk.go(0, 1.0) && walk.total > 0.0 && walk.total.is_finite()) {
        return None;
    }
    let marginals = options
        .iter()
        .zip(&walk.sums)
        .map(|(o, s)| {
            o.iter()
                .zip(s)
                .filter_map(|(&(m, _), &sum)| m.map(|c| (ms[c], sum / walk.total)))
                .collect()
        })
        .collect();
    Some((marginals, walk.count))
}

/// The track's update from its detection weights `β_tm` (summing to
/// `total`): the Kalman update for a single weight 1 (NN/GNN), else the
/// moments of the PDA mixture with "none is mine" at `1 − total`.
fn mixture_update(
    track: &Estimate,
    weights: &[(usize, f64)],
    total: f64,
    scan: &Scan,
    kalman: &KalmanModel,
    r2: f64,
    settings: &AssociationSettings,
) -> Estimate {
    let update = |m: usize| kalman.update(track, scan.measurements[m].y, r2);
    if let [(m, b)] = weights {
        if *b == 1.0 {
            return update(*m);
        }
    }
    let none = if settings.negative_information {
        missed_detection(track, scan.camera, scan.half, scan.p_detect)
    } else {
        *track
    };
    let beta0 = (1.0 - total).max(0.0);
    let mut parts: Vec<(f64, Estimate)> = Vec::with_capacity(weights.len() + 1);
    if beta0 > 0.0 {
        parts.push((beta0, none));
    }
    parts.extend(weights.iter().map(|&(m, b)| (b, update(m))));
    moment_match(&parts)
}

/// The Gaussian with the mean and covariance of a mixture `Σ w_i N(e_i)`
/// (weights summing to 1 up to rounding; normalised here).
pub fn moment_match(parts: &[(f64, Estimate)]) -> Estimate {
    let wsum: f64 = parts.iter().map(|(w, _)| w).sum();
    let mean: Vector4<f64> = parts
        .iter()
        .fold(Vector4::zeros(), |acc, (w, e)| acc + e.mean * (*w / wsum));
    let cov: Matrix4<f64> = parts.iter().fold(Matrix4::zeros(), |acc, (w, e)| {
        let d = e.mean - mean;
        acc + (e.cov + d * d.transpose()) * (*w / wsum)
    });
    Estimate {
        mean,
        cov: (cov + cov.transpose()) * 0.5,
    }
}
