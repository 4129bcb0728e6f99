//! An independent check of the data association (issue 24, part 6;
//! `src/estimate/association.rs`): on seeded random scans
//! (`support/association_cases.rs`), every result of the public API is
//! recomputed here from first principles, with none of the module's code —
//! its own 2×2 algebra (Cholesky factors of `S`), its own gate, footprint
//! mass (libm's `erfc`) and weights, and brute force:
//!
//! - JPDA: every map track → {none} ∪ detections, kept when injective and
//!   made of gated pairs only, weighted by `Π w`; the marginals are the
//!   normalised sums (the whole scan at once, not per cluster);
//! - PDA: `β_tm = w_tm / (w_t0 + Σ_m w_tm)` per track;
//! - GNN: the hypothesis of largest weight product;
//! - NN: tracks in index order, each the nearest (least d²) gated detection
//!   not yet taken;
//! - the PDA/JPDA update: the moments of the mixture of the prior and the
//!   Kalman updates (`P − G Gᵀ`, `G = P Cᵀ L⁻ᵀ`), NN/GNN's Kalman update;
//! - JPDA with a cap under a cluster's hypothesis count: PDA for that
//!   cluster's tracks, one fallback counted.
//!
//! Agreement is asserted to [`TOL`] relative (weights: relative to the
//! value; means and covariances: relative to the prior's standard deviations
//! `√P_ii`, `√(P_ii P_jj)`). Each test prints its largest difference
//! (`--nocapture`). Cases within 1e-9 of a gate boundary or of a GNN tie are
//! skipped (counted, and required to be rare).

#[path = "support/association_cases.rs"]
mod cases;

use cases::{case, Case};
use castaway::estimate::association::{
    associate, association_weights, AssociationSettings, AssociationStats, CLUTTER_FLOOR,
};
use castaway::estimate::kalman::{Estimate, KalmanModel};
use castaway::estimate::Association;
use castaway::model::gaussian::TAIL_CUTOFF;

const TOL: f64 = 1e-12;
const CASES: u64 = 3000;

/// The reference weights of a case: per track `P_D,t`, the miss weight,
/// per detection `Some((w_tm, d²))` when gated.
struct Weights {
    miss: Vec<f64>,
    w: Vec<Vec<Option<(f64, f64)>>>,
    /// Some pair within 1e-9 (relative) of the gate boundary.
    borderline: bool,
}

/// Upper tail of the standard normal.
fn q(x: f64) -> f64 {
    0.5 * libm::erfc(x / std::f64::consts::SQRT_2)
}

/// Mass of `N(m, s²)` in `[c − l, c + l]`, from the tails, with the
/// documented cut-off of `castaway::model::gaussian::interval_mass`: 0 when
/// the footprint is more than [`TAIL_CUTOFF`] deviations away, and a tail
/// beyond it dropped.
fn mass_1d(m: f64, s: f64, c: f64, l: f64) -> f64 {
    let (near, far) = (((m - c).abs() - l) / s, ((m - c).abs() + l) / s);
    let tail = |x: f64| if x > TAIL_CUTOFF { 0.0 } else { q(x) };
    if near > TAIL_CUTOFF {
        0.0
    } else if near >= 0.0 {
        q(near) - tail(far)
    } else {
        1.0 - q(-near) - tail(far)
    }
}

/// The lower Cholesky factor `(l11, l21, l22)` of the innovation covariance
/// `S = C P Cᵀ + σ² I`.
fn chol_s(p: &nalgebra::Matrix4<f64>, sigma: f64) -> (f64, f64, f64) {
    let r2 = sigma * sigma;
    let l11 = (p[(0, 0)] + r2).sqrt();
    let l21 = p[(1, 0)] / l11;
    let l22 = (p[(1, 1)] + r2 - l21 * l21).sqrt();
    (l11, l21, l22)
}

/// `z = L⁻¹ ν` for the innovation of `y`.
fn whiten(track: &Estimate, y: [f64; 2], l: (f64, f64, f64)) -> (f64, f64) {
    let z1 = (y[0] - track.mean[0]) / l.0;
    let z2 = (y[1] - track.mean[1] - l.1 * z1) / l.2;
    (z1, z2)
}

fn reference_weights(c: &Case) -> Weights {
    // The chi-square quantile of 2 degrees of freedom: 1 − e^{−g²/2} = P_G.
    let g2 = -2.0 * (-c.gate_probability).ln_1p();
    let lambda = if c.clutter_density > 0.0 {
        c.clutter_density
    } else {
        CLUTTER_FLOOR
    };
    let mut borderline = false;
    let mut miss = Vec::new();
    let mut w = Vec::new();
    for t in &c.tracks {
        let mass = mass_1d(t.mean[0], t.cov[(0, 0)].sqrt(), c.camera[0], c.half.0)
            * mass_1d(t.mean[1], t.cov[(1, 1)].sqrt(), c.camera[1], c.half.1);
        let pd = c.p_detect * mass;
        miss.push(1.0 - pd * c.gate_probability);
        let l = chol_s(&t.cov, c.sigma);
        let row = c
            .measurements
            .iter()
            .map(|m| {
                let (z1, z2) = whiten(t, m.y, l);
                let d2 = z1 * z1 + z2 * z2;
                borderline |= (d2 - g2).abs() <= 1e-9 * g2;
                let density = (-0.5 * d2).exp() / (2.0 * std::f64::consts::PI * l.0 * l.2);
                // A pair of weight 0 (a track the drone cannot detect,
                // P_D,t = 0) is no hypothesis: not gated.
                let w = pd * density / lambda;
                (d2 <= g2 && w > 0.0).then_some((w, d2))
            })
            .collect();
        w.push(row);
    }
    Weights {
        miss,
        w,
        borderline,
    }
}

/// One joint hypothesis: per track `None` or its detection, and its weight.
struct Hypothesis {
    choice: Vec<Option<usize>>,
    weight: f64,
}

/// Every injective map of `tracks` to {none} ∪ detections made of gated
/// pairs (brute force over all `(M + 1)^T` maps).
fn hypotheses(wt: &Weights, tracks: &[usize], n_meas: usize) -> Vec<Hypothesis> {
    let n = tracks.len();
    let total = (n_meas + 1).pow(n as u32);
    let mut out = Vec::new();
    for code in 0..total {
        let (mut rest, mut choice, mut weight) = (code, vec![None; n], 1.0);
        let mut ok = true;
        for (k, &t) in tracks.iter().enumerate() {
            let digit = rest % (n_meas + 1);
            rest /= n_meas + 1;
            if digit == 0 {
                weight *= wt.miss[t];
            } else if let Some((w, _)) = wt.w[t][digit - 1] {
                choice[k] = Some(digit - 1);
                weight *= w;
            } else {
                ok = false;
            }
        }
        let mut seen = vec![false; n_meas];
        for m in choice.iter().flatten() {
            ok &= !std::mem::replace(&mut seen[*m], true);
        }
        if ok {
            out.push(Hypothesis { choice, weight });
        }
    }
    out
}

/// Per track, per detection, the reference JPDA marginal (0 when ungated),
/// over the hypotheses of `tracks`.
fn marginals(hs: &[Hypothesis], n_tracks: usize, tracks: &[usize], n_meas: usize) -> Vec<Vec<f64>> {
    let total: f64 = hs.iter().map(|h| h.weight).sum();
    let mut beta = vec![vec![0.0; n_meas]; n_tracks];
    for h in hs {
        for (k, m) in h.choice.iter().enumerate() {
            if let Some(m) = m {
                beta[tracks[k]][*m] += h.weight / total;
            }
        }
    }
    beta
}

fn pda_reference(wt: &Weights) -> Vec<Vec<f64>> {
    wt.w.iter()
        .zip(&wt.miss)
        .map(|(row, miss)| {
            let total = miss + row.iter().flatten().map(|(w, _)| w).sum::<f64>();
            row.iter()
                .map(|o| o.map_or(0.0, |(w, _)| w / total))
                .collect()
        })
        .collect()
}

/// The clusters: tracks joined by a shared gated detection (tracks with no
/// gated detection belong to none), each ascending.
fn clusters(wt: &Weights, n_meas: usize) -> Vec<Vec<usize>> {
    let n = wt.miss.len();
    let linked =
        |a: usize, b: usize| (0..n_meas).any(|m| wt.w[a][m].is_some() && wt.w[b][m].is_some());
    let mut label: Vec<Option<usize>> = vec![None; n];
    let mut out: Vec<Vec<usize>> = Vec::new();
    for s in 0..n {
        if label[s].is_some() || wt.w[s].iter().all(Option::is_none) {
            continue;
        }
        let (id, mut stack, mut members) = (out.len(), vec![s], Vec::new());
        label[s] = Some(id);
        while let Some(a) = stack.pop() {
            members.push(a);
            for (b, l) in label.iter_mut().enumerate() {
                if l.is_none() && linked(a, b) {
                    *l = Some(id);
                    stack.push(b);
                }
            }
        }
        members.sort_unstable();
        out.push(members);
    }
    out
}

fn settings(c: &Case, method: Association, cap: u64) -> AssociationSettings {
    AssociationSettings {
        method,
        gate_probability: c.gate_probability,
        clutter_density: c.clutter_density,
        max_hypotheses: cap,
        negative_information: false,
    }
}

/// The module's weights as a dense matrix (0 where it lists none), checking
/// that it lists detections in ascending order.
fn dense(out: &[Vec<(usize, f64)>], n_meas: usize) -> Vec<Vec<f64>> {
    out.iter()
        .map(|row| {
            assert!(
                row.windows(2).all(|p| p[0].0 < p[1].0),
                "ascending: {row:?}"
            );
            let mut d = vec![0.0; n_meas];
            for &(m, b) in row {
                d[m] = b;
            }
            d
        })
        .collect()
}

/// Largest relative difference of two weight matrices; a weight listed by
/// one side only fails at once.
fn weight_diff(got: &[Vec<f64>], want: &[Vec<f64>], what: &str, seed: u64) -> f64 {
    let mut worst: f64 = 0.0;
    for (t, (g, w)) in got.iter().zip(want).enumerate() {
        for (m, (&a, &b)) in g.iter().zip(w).enumerate() {
            assert_eq!(
                a == 0.0,
                b == 0.0,
                "{what} case {seed}: track {t} detection {m}: {a} vs {b}"
            );
            if b != 0.0 {
                worst = worst.max((a - b).abs() / b.abs());
            }
        }
    }
    worst
}

/// Runs `check` on every case that is not within rounding of a gate
/// boundary; returns how many were skipped.
fn for_cases(huge: bool, mut check: impl FnMut(u64, &Case, &Weights)) -> u64 {
    let mut skipped = 0;
    for seed in 0..CASES {
        let c = case(seed, huge);
        let wt = reference_weights(&c);
        if wt.borderline {
            skipped += 1;
            continue;
        }
        check(seed, &c, &wt);
    }
    assert!(skipped <= CASES / 100, "{skipped} borderline cases");
    skipped
}

fn report(what: &str, worst: f64, skipped: u64) {
    eprintln!(
        "{what}: largest relative difference {worst:.3e} over {CASES} cases ({skipped} skipped)"
    );
    assert!(worst <= TOL, "{what}: {worst:e} > {TOL:e}");
}

#[test]
fn pda_weights_match_the_reference() {
    let mut worst: f64 = 0.0;
    let skipped = for_cases(false, |seed, c, wt| {
        let mut stats = AssociationStats::default();
        let got = association_weights(
            &c.tracks,
            &c.scan(),
            &settings(c, Association::Pda, 1000),
            &mut stats,
        );
        let got = dense(&got, c.measurements.len());
        worst = worst.max(weight_diff(&got, &pda_reference(wt), "pda", seed));
    });
    report("pda β", worst, skipped);
}

#[test]
fn jpda_marginals_match_brute_force_enumeration() {
    let (mut worst, mut joint, mut shared) = (0.0f64, 0.0f64, 0u64);
    let skipped = for_cases(false, |seed, c, wt| {
        let n_meas = c.measurements.len();
        let all: Vec<usize> = (0..c.tracks.len()).collect();
        let want = marginals(&hypotheses(wt, &all, n_meas), all.len(), &all, n_meas);
        let mut stats = AssociationStats::default();
        let s = settings(c, Association::Jpda, u64::MAX);
        let got = dense(
            &association_weights(&c.tracks, &c.scan(), &s, &mut stats),
            n_meas,
        );
        worst = worst.max(weight_diff(&got, &want, "jpda", seed));
        // The counters: one per cluster, its feasible hypotheses, no fallback.
        let cl = clusters(wt, n_meas);
        let count: usize = cl.iter().map(|ts| hypotheses(wt, ts, n_meas).len()).sum();
        assert_eq!(
            (stats.clusters, stats.hypotheses, stats.fallbacks),
            (cl.len() as u64, count as u64, 0),
            "jpda counters, case {seed}"
        );
        // Not PDA in disguise: how far the joint marginals move from PDA's.
        for (a, b) in want
            .iter()
            .flatten()
            .zip(pda_reference(wt).iter().flatten())
        {
            joint = joint.max((a - b).abs());
        }
        shared += u64::from(cl.iter().any(|ts| ts.len() > 1));
    });
    eprintln!(
        "jpda: {shared} cases with a cluster of 2+ tracks; largest |β_jpda − β_pda| {joint:.3}"
    );
    assert!(
        shared > CASES / 5 && joint > 0.3,
        "the cases must exercise joint hypotheses"
    );
    report("jpda β", worst, skipped);
}

#[test]
fn jpda_over_the_cap_falls_back_to_pda_and_counts_it() {
    let (mut worst, mut fell, mut kept) = (0.0f64, 0u64, 0u64);
    let skipped = for_cases(false, |seed, c, wt| {
        let n_meas = c.measurements.len();
        let cl = clusters(wt, n_meas);
        let counts: Vec<u64> = cl
            .iter()
            .map(|ts| hypotheses(wt, ts, n_meas).len() as u64)
            .collect();
        let Some(&most) = counts.iter().max() else {
            return;
        };
        // A cap under the largest cluster's count (some smaller ones may fit).
        let cap = 1 + seed % most.saturating_sub(1).max(1);
        let pda = pda_reference(wt);
        let mut want = vec![vec![0.0; n_meas]; c.tracks.len()];
        let (mut fallbacks, mut enumerated) = (0, 0);
        for (ts, &n) in cl.iter().zip(&counts) {
            let beta = if n > cap {
                fallbacks += 1;
                pda.clone()
            } else {
                enumerated += n;
                marginals(&hypotheses(wt, ts, n_meas), c.tracks.len(), ts, n_meas)
            };
            for &t in ts {
                want[t] = beta[t].clone();
            }
        }
        let mut stats = AssociationStats::default();
        let s = settings(c, Association::Jpda, cap);
        let got = dense(
            &association_weights(&c.tracks, &c.scan(), &s, &mut stats),
            n_meas,
        );
        worst = worst.max(weight_diff(&got, &want, "capped jpda", seed));
        assert_eq!(
            (stats.clusters, stats.hypotheses, stats.fallbacks),
            (cl.len() as u64, enumerated, fallbacks),
            "capped jpda counters, case {seed} (cap {cap})"
        );
        fell += fallbacks;
        kept += cl.len() as u64 - fallbacks;
    });
    eprintln!("capped jpda: {fell} clusters fell back, {kept} enumerated");
    assert!(fell > CASES / 2 && kept > CASES / 10);
    report("capped jpda β", worst, skipped);
}

/// The hypothesis of largest weight product, `None` when the runner-up is
/// within 1e-9 (relative) of it.
fn best_hypothesis(wt: &Weights, n_tracks: usize, n_meas: usize) -> Option<Vec<Option<usize>>> {
    let all: Vec<usize> = (0..n_tracks).collect();
    let mut hs = hypotheses(wt, &all, n_meas);
    hs.sort_by(|a, b| b.weight.total_cmp(&a.weight));
    let clear = hs.len() == 1 || hs[1].weight < hs[0].weight * (1.0 - 1e-9);
    clear.then(|| hs.swap_remove(0).choice)
}

/// The documented nearest neighbour: tracks in index order, each the
/// gated detection of least d² not yet taken.
fn nearest_neighbour(wt: &Weights) -> Vec<Option<usize>> {
    let mut taken = Vec::new();
    wt.w.iter()
        .map(|row| {
            let best = row
                .iter()
                .enumerate()
                .filter_map(|(m, o)| o.map(|(_, d2)| (m, d2)))
                .filter(|(m, _)| !taken.contains(m))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(m, _)| m);
            taken.extend(best);
            best
        })
        .collect()
}

/// The module's NN/GNN choice per track (weight exactly 1).
fn choices(out: &[Vec<(usize, f64)>]) -> Vec<Option<usize>> {
    out.iter()
        .map(|row| match row.as_slice() {
            [] => None,
            [(m, b)] if *b == 1.0 => Some(*m),
            other => panic!("not a single choice: {other:?}"),
        })
        .collect()
}

#[test]
fn gnn_takes_the_hypothesis_of_largest_weight() {
    let (mut ties, mut differs_from_nn) = (0u64, 0u64);
    for_cases(false, |seed, c, wt| {
        let Some(want) = best_hypothesis(wt, c.tracks.len(), c.measurements.len()) else {
            ties += 1;
            return;
        };
        let mut stats = AssociationStats::default();
        let s = settings(c, Association::Gnn, 1000);
        let got = choices(&association_weights(&c.tracks, &c.scan(), &s, &mut stats));
        assert_eq!(got, want, "gnn case {seed}");
        differs_from_nn += u64::from(want != nearest_neighbour(wt));
    });
    eprintln!("gnn: {ties} near-ties skipped; {differs_from_nn} cases where GNN and NN differ");
    assert!(ties <= CASES / 100 && differs_from_nn > CASES / 20);
}

#[test]
fn nn_takes_the_nearest_free_detection_in_track_order() {
    for_cases(false, |seed, c, wt| {
        let mut stats = AssociationStats::default();
        let s = settings(c, Association::Nn, 1000);
        let got = choices(&association_weights(&c.tracks, &c.scan(), &s, &mut stats));
        assert_eq!(got, nearest_neighbour(wt), "nn case {seed}");
    });
}

/// The Kalman update with `y`: `m + G z`, `P − G Gᵀ`, `G = P Cᵀ L⁻ᵀ`.
fn kalman(track: &Estimate, y: [f64; 2], sigma: f64) -> Estimate {
    let p = &track.cov;
    let l = chol_s(p, sigma);
    let (z1, z2) = whiten(track, y, l);
    let g: Vec<[f64; 2]> = (0..4)
        .map(|i| {
            let g0 = p[(i, 0)] / l.0;
            [g0, (p[(i, 1)] - g0 * l.1) / l.2]
        })
        .collect();
    let mut out = *track;
    for i in 0..4 {
        out.mean[i] += g[i][0] * z1 + g[i][1] * z2;
        for j in 0..4 {
            out.cov[(i, j)] -= g[i][0] * g[j][0] + g[i][1] * g[j][1];
        }
    }
    out
}

/// The mean and covariance of `β_0·N(prior) + Σ_m β_m·N(update with m)`.
fn mixture(track: &Estimate, beta: &[f64], c: &Case) -> Estimate {
    let beta0 = 1.0 - beta.iter().sum::<f64>();
    let mut parts = vec![(beta0, *track)];
    for (m, &b) in beta.iter().enumerate().filter(|(_, &b)| b > 0.0) {
        parts.push((b, kalman(track, c.measurements[m].y, c.sigma)));
    }
    let mut mean = [0.0; 4];
    for (b, e) in &parts {
        for (i, x) in mean.iter_mut().enumerate() {
            *x += b * e.mean[i];
        }
    }
    let mut out = *track;
    for i in 0..4 {
        out.mean[i] = mean[i];
        for j in 0..4 {
            out.cov[(i, j)] = parts
                .iter()
                .map(|(b, e)| b * (e.cov[(i, j)] + (e.mean[i] - mean[i]) * (e.mean[j] - mean[j])))
                .sum();
        }
    }
    out
}

/// The difference of two estimates relative to the prior's deviations.
fn estimate_diff(got: &Estimate, want: &Estimate, prior: &Estimate) -> f64 {
    let sd: Vec<f64> = (0..4).map(|i| prior.cov[(i, i)].sqrt()).collect();
    let mut worst: f64 = 0.0;
    for i in 0..4 {
        worst = worst.max((got.mean[i] - want.mean[i]).abs() / sd[i]);
        for j in 0..4 {
            worst = worst.max((got.cov[(i, j)] - want.cov[(i, j)]).abs() / (sd[i] * sd[j]));
        }
    }
    worst
}

/// The reference weights of `method` per track (dense) and the update
/// each implies (`None`: the track takes no detection).
fn reference_updates(
    c: &Case,
    wt: &Weights,
    method: Association,
) -> (Vec<Vec<f64>>, Vec<Option<Estimate>>) {
    let (n, n_meas) = (c.tracks.len(), c.measurements.len());
    let one_hot = |ch: Vec<Option<usize>>| -> Vec<Vec<f64>> {
        ch.iter()
            .map(|o| {
                (0..n_meas)
                    .map(|m| f64::from(u8::from(*o == Some(m))))
                    .collect()
            })
            .collect()
    };
    let all: Vec<usize> = (0..n).collect();
    let beta = match method {
        Association::Nn => one_hot(nearest_neighbour(wt)),
        Association::Gnn => one_hot(best_hypothesis(wt, n, n_meas).expect("no tie")),
        Association::Pda => pda_reference(wt),
        Association::Jpda => marginals(&hypotheses(wt, &all, n_meas), n, &all, n_meas),
    };
    let updates = beta
        .iter()
        .zip(&c.tracks)
        .map(|(b, t)| match b.iter().position(|&x| x == 1.0) {
            _ if b.iter().all(|&x| x == 0.0) => None,
            Some(m) if matches!(method, Association::Nn | Association::Gnn) => {
                Some(kalman(t, c.measurements[m].y, c.sigma))
            }
            _ => Some(mixture(t, b, c)),
        })
        .collect();
    (beta, updates)
}

#[test]
fn updates_are_the_kalman_update_or_the_moment_matched_mixture() {
    let kalman_model = KalmanModel::new(1.0, 0.1);
    let methods = [
        Association::Nn,
        Association::Gnn,
        Association::Pda,
        Association::Jpda,
    ];
    let mut worst = [0.0f64; 4];
    let skipped = for_cases(false, |seed, c, wt| {
        for (k, &method) in methods.iter().enumerate() {
            if method == Association::Gnn
                && best_hypothesis(wt, c.tracks.len(), c.measurements.len()).is_none()
            {
                continue;
            }
            let (beta, want) = reference_updates(c, wt, method);
            let out = associate(
                &c.tracks,
                &c.scan(),
                &kalman_model,
                &settings(c, method, u64::MAX),
                &c.owners,
            );
            for (t, (g, w)) in out.tracks.iter().zip(&want).enumerate() {
                match (g, w) {
                    (None, None) => {}
                    (Some(g), Some(w)) => {
                        worst[k] = worst[k].max(estimate_diff(g, w, &c.tracks[t]))
                    }
                    _ => panic!("{method:?} case {seed} track {t}: {g:?} vs {w:?}"),
                }
            }
            // The counters of the update weight and of its wrong part.
            let seen = want.iter().filter(|w| w.is_some()).count() as u64;
            let weight: f64 = beta.iter().flatten().sum();
            let wrong: f64 = beta
                .iter()
                .enumerate()
                .flat_map(|(t, b)| {
                    b.iter()
                        .enumerate()
                        .filter(move |(m, _)| c.measurements[*m].origin != Some(c.owners[t]))
                        .map(|(_, x)| *x)
                })
                .sum();
            let s = &out.stats;
            assert_eq!(s.updates, seen, "{method:?} case {seed}: updates");
            assert!(
                (s.update_weight - weight).abs() <= TOL * weight.max(1.0),
                "{method:?} case {seed}: update weight"
            );
            assert!(
                (s.wrong_weight - wrong).abs() <= TOL * weight.max(1.0),
                "{method:?} case {seed}: wrong weight"
            );
        }
    });
    for (method, w) in methods.iter().zip(worst) {
        report(
            &format!("{} update (mean, covariance)", method.name()),
            w,
            skipped,
        );
    }
}
