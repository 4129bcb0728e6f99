//! `castaway merge DIR… --out DIR`: combines the output folders of a sharded
//! sweep (or of comparisons run apart) into exactly what one run writes: the
//! union of the rows, rewritten in canonical order (so `runs.csv` is
//! byte-identical to an unsharded run's), the manifest, the cell scenarios and
//! a regenerated report (`report.md` and `index.html`).

use std::path::{Path, PathBuf};

use super::compare::CompareManifest;
use super::sweep::SweepManifest;
use super::{other, read_manifest, write_manifest};
use crate::error::Error;
use crate::scenario::ScenarioError;

/// `castaway merge` arguments.
#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// Output folders of the shards (of `castaway sweep --shard` or `castaway compare`).
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Folder to write the merged results to.
    #[arg(long)]
    pub out: PathBuf,
}

fn bad(dir: &Path, message: impl Into<String>) -> Error {
    Error::Input(ScenarioError::invalid(
        &dir.join("manifest.json").display().to_string(),
        "manifest",
        message,
    ))
}

fn kind_of(dir: &Path) -> Result<String, Error> {
    let v: Option<serde_json::Value> = read_manifest(dir)?;
    let v = v.ok_or_else(|| {
        bad(
            dir,
            "is missing: not an output folder of castaway sweep or compare",
        )
    })?;
    Ok(v.get("kind")
        .and_then(|k| k.as_str())
        .unwrap_or_default()
        .to_string())
}

/// `castaway merge`.
///
/// # Errors
/// Input errors for folders that are not results of one experiment;
/// conflicting rows; I/O errors.
pub fn run(args: &MergeArgs) -> Result<(), Error> {
    // The same folder named twice (by any spelling of its path) is refused.
    let folders: Vec<String> = args
        .dirs
        .iter()
        .map(|d| {
            std::fs::canonicalize(d)
                .unwrap_or_else(|_| d.clone())
                .display()
                .to_string()
        })
        .collect();
    crate::error::check_distinct("command line", "input folders", &folders)?;
    let kind = kind_of(&args.dirs[0])?;
    for d in &args.dirs[1..] {
        if kind_of(d)? != kind {
            return Err(bad(
                d,
                format!("is not a `{kind}` folder like {}", args.dirs[0].display()),
            ));
        }
    }
    match kind.as_str() {
        "sweep" => merge_sweeps(args),
        "compare" => merge_compares(args),
        k => Err(bad(&args.dirs[0], format!("unknown kind `{k}`"))),
    }
}

/// Writes the union of the inputs' `environments.json`, restricted to the
/// environments of the merged rows, to the output folder.
fn merge_environments(args: &MergeArgs, out: &super::Store) -> Result<(), Error> {
    use crate::environment::{Environments, ENVIRONMENTS_FILE};
    let mut all = Environments::default();
    for d in &args.dirs {
        let envs = Environments::read(d).map_err(|m| {
            Error::Input(ScenarioError::Parse {
                file: d.join(ENVIRONMENTS_FILE).display().to_string(),
                message: m,
            })
        })?;
        all.absorb(&envs);
    }
    let used = super::env_counts(out)?;
    all.restricted(used.keys().map(String::as_str))
        .write(&args.out)
        .map_err(other)
}

fn merge_sweeps(args: &MergeArgs) -> Result<(), Error> {
    let mut manifest: Option<SweepManifest> = None;
    let mut inputs = Vec::new();
    for d in &args.dirs {
        let m: SweepManifest = read_manifest(d)?.ok_or_else(|| bad(d, "is missing"))?;
        if let Some(first) = &manifest {
            if let Some(what) = first.first_difference(&m) {
                return Err(bad(
                    d,
                    format!(
                        "differs from {} in its {what}: the rows were not made by the same code and experiment",
                        args.dirs[0].display()
                    ),
                ));
            }
            if let Some(diff) = crate::diff::first_difference(first, &m) {
                return Err(bad(
                    d,
                    format!(
                        "describes another experiment than {}: its manifest differs in {diff}",
                        args.dirs[0].display()
                    ),
                ));
            }
        }
        let (store, _) = m.open_store(d, false)?;
        inputs.push(store);
        manifest.get_or_insert(m);
    }
    let Some(manifest) = manifest else {
        return Err(other(anyhow::anyhow!("no input folders")));
    };
    let (mut out, _) = manifest.open_store(&args.out, true)?;
    for s in &inputs {
        for (key, records) in s.missions() {
            out.insert_checked(key, records)?;
        }
    }
    write_manifest(&args.out, &manifest)?;
    out.write_canonical()?;
    merge_environments(args, &out)?;
    super::sweep::report_from_store(&args.out, &manifest, &out)?;
    println!(
        "merge: {} missions of {} expected from {} folders → {}",
        out.len(),
        manifest.cells().len() as u64 * manifest.seeds,
        args.dirs.len(),
        args.out.join("runs.csv").display()
    );
    Ok(())
}

fn merge_compares(args: &MergeArgs) -> Result<(), Error> {
    let mut manifest: Option<CompareManifest> = None;
    let mut inputs = Vec::new();
    for d in &args.dirs {
        let m: CompareManifest = read_manifest(d)?.ok_or_else(|| bad(d, "is missing"))?;
        let (store, _) = m.open_store(d, false)?;
        inputs.push(store);
        manifest = Some(match manifest {
            None => m,
            Some(acc) => {
                acc.compatible(&m)
                    .map_err(|what| bad(d, format!("{what} differs from the other folders")))?;
                acc.union(&m)
            }
        });
    }
    let Some(manifest) = manifest else {
        return Err(other(anyhow::anyhow!("no input folders")));
    };
    let (mut out, _) = manifest.open_store(&args.out, true)?;
    for s in &inputs {
        for (key, records) in s.missions() {
            out.insert_checked(key, records)?;
        }
    }
    write_manifest(&args.out, &manifest)?;
    out.write_canonical()?;
    merge_environments(args, &out)?;
    super::compare::report_from_store(&args.out, &manifest, &out)?;
    println!(
        "merge: {} missions from {} folders → {}",
        out.len(),
        args.dirs.len(),
        args.out.join("runs.csv").display()
    );
    Ok(())
}
