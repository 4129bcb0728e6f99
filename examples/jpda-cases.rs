//! Writes seeded association cases and castaway's JPDA and PDA results on
//! them, for Stone Soup to recompute (`scripts/jpda-stonesoup.py`; issue 24,
//! part 6; docs/ASSOCIATION.md, "Independent checks").
//!
//! ```text
//! cargo run --release --example jpda-cases -- OUT.json [--cases N]
//! ```
//!
//! The cases are those of `tests/association_reference.rs`
//! (`tests/support/association_cases.rs`) with a footprint of half extents
//! 1e6 m, so that every track's detection probability is `p(z)` (Stone
//! Soup's `PDAHypothesiser` has one `prob_detect`). Per case: the tracks
//! (mean and 4×4 covariance in castaway's `[x, y, vx, vy]` order), the
//! detections, σ, `p_detect`, `gate_probability`, the clutter density λ as
//! set and as the weights use it (`lambda`: the floor when it is 0), and per
//! method (`jpda`, `pda`) each track's weights of the detections (0 when
//! not gated), of "none is mine", and its updated estimate (the prior when
//! it takes no detection, `seen` false). "None is mine" is the prior
//! (`negative_information` off; with this footprint the missed-detection
//! update would leave the prior's shape unchanged anyway). The file has one
//! case a line; `results/clutter/stonesoup-jpda/` holds cases 0–29 (`--cases
//! 30`) and Stone Soup's agreement on them and on 2,000.

#[path = "../tests/support/association_cases.rs"]
mod cases;

use std::path::PathBuf;

use castaway::estimate::association::{
    associate, association_weights, AssociationSettings, AssociationStats, CLUTTER_FLOOR,
};
use castaway::estimate::kalman::{Estimate, KalmanModel};
use castaway::estimate::Association;
use clap::Parser;
use serde::Serialize;

#[derive(Parser)]
#[command(about = "Seeded association cases and castaway's JPDA/PDA results, as JSON")]
struct Args {
    /// The JSON file to write.
    out: PathBuf,
    /// How many cases (seeds 0..N).
    #[arg(long, default_value_t = 200)]
    cases: u64,
}

#[derive(Serialize)]
struct Gaussian {
    mean: [f64; 4],
    cov: [[f64; 4]; 4],
}

impl From<&Estimate> for Gaussian {
    fn from(e: &Estimate) -> Gaussian {
        let mut cov = [[0.0; 4]; 4];
        for (i, row) in cov.iter_mut().enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                *x = e.cov[(i, j)];
            }
        }
        Gaussian {
            mean: [e.mean[0], e.mean[1], e.mean[2], e.mean[3]],
            cov,
        }
    }
}

#[derive(Serialize)]
struct Track {
    /// Per detection its weight β_tm (0: not gated).
    beta: Vec<f64>,
    /// β_t0, "none is mine".
    beta_miss: f64,
    /// Whether the track took some detection weight.
    seen: bool,
    updated: Gaussian,
}

#[derive(Serialize)]
struct Method {
    tracks: Vec<Track>,
    clusters: u64,
    hypotheses: u64,
    fallbacks: u64,
}

#[derive(Serialize)]
struct CaseOut {
    seed: u64,
    tracks: Vec<Gaussian>,
    detections: Vec<[f64; 2]>,
    sigma: f64,
    p_detect: f64,
    gate_probability: f64,
    clutter_density: f64,
    lambda: f64,
    jpda: Method,
    pda: Method,
}

/// The file: a header, and the cases one a line ([`to_text`]).
struct File {
    about: &'static str,
    command: &'static str,
    state_order: [&'static str; 4],
    footprint_half_extent: f64,
    cases: Vec<CaseOut>,
}

fn method(c: &cases::Case, which: Association) -> Method {
    let settings = AssociationSettings {
        method: which,
        gate_probability: c.gate_probability,
        clutter_density: c.clutter_density,
        max_hypotheses: u64::MAX,
        negative_information: false,
    };
    let scan = c.scan();
    let mut stats = AssociationStats::default();
    let weights = association_weights(&c.tracks, &scan, &settings, &mut stats);
    let kalman = KalmanModel::new(1.0, 0.1);
    let out = associate(&c.tracks, &scan, &kalman, &settings, &c.owners);
    let tracks = weights
        .iter()
        .zip(&out.tracks)
        .zip(&c.tracks)
        .map(|((w, updated), prior)| {
            let mut beta = vec![0.0; c.measurements.len()];
            for &(m, b) in w {
                beta[m] = b;
            }
            Track {
                beta_miss: 1.0 - beta.iter().sum::<f64>(),
                beta,
                seen: updated.is_some(),
                updated: updated.as_ref().unwrap_or(prior).into(),
            }
        })
        .collect();
    Method {
        tracks,
        clusters: stats.clusters,
        hypotheses: stats.hypotheses,
        fallbacks: stats.fallbacks,
    }
}

/// The file as JSON with one case a line (compact: the committed sample
/// stays small, and a diff names the case).
fn to_text(file: &File) -> anyhow::Result<String> {
    let mut text = format!(
        "{{\n\"about\": {},\n\"command\": {},\n\"state_order\": {},\n\"footprint_half_extent\": {},\n\"cases\": [\n",
        serde_json::to_string(file.about)?,
        serde_json::to_string(file.command)?,
        serde_json::to_string(&file.state_order)?,
        serde_json::to_string(&file.footprint_half_extent)?,
    );
    let lines = file
        .cases
        .iter()
        .map(serde_json::to_string)
        .collect::<Result<Vec<_>, _>>()?;
    text += &lines.join(",\n");
    text += "\n]\n}\n";
    Ok(text)
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let cases = (0..args.cases)
        .map(|seed| {
            let c = cases::case(seed, true);
            CaseOut {
                seed,
                tracks: c.tracks.iter().map(Gaussian::from).collect(),
                detections: c.measurements.iter().map(|m| m.y).collect(),
                sigma: c.sigma,
                p_detect: c.p_detect,
                gate_probability: c.gate_probability,
                clutter_density: c.clutter_density,
                lambda: if c.clutter_density > 0.0 {
                    c.clutter_density
                } else {
                    CLUTTER_FLOOR
                },
                jpda: method(&c, Association::Jpda),
                pda: method(&c, Association::Pda),
            }
        })
        .collect();
    let file = File {
        about: "castaway's JPDA and PDA on seeded scans (examples/jpda-cases.rs), for scripts/jpda-stonesoup.py",
        command: "cargo run --release --example jpda-cases -- OUT.json",
        state_order: ["x", "y", "vx", "vy"],
        footprint_half_extent: cases::HUGE,
        cases,
    };
    let text = to_text(&file)?;
    std::fs::write(&args.out, text)
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", args.out.display()))?;
    println!("wrote {} cases to {}", file.cases.len(), args.out.display());
    Ok(())
}
