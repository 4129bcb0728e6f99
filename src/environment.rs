//! Where rows were made: the [`Environment`] of a run (castaway version, code
//! fingerprint, git commit, CPU, cores, OS, rustc, backend crates, MILP
//! backends compiled in), stored *with the rows* rather than read at render
//! time (REPORTING.md, "Environment"). Every command that writes timed rows
//! (`sweep`, `compare`, `solve`) records the environment of the process that
//! made each row in the row's `env` column (its [`Environment::id`]) and the
//! environment itself in the folder's `environments.json`; a report lists
//! every environment its rows came from, with its row count, and never the
//! renderer's. A resume that runs nothing leaves `environments.json` as it
//! was; `merge` takes the union of its inputs'.
//!
//! `environments.json` (pretty JSON, one object keyed by id, ids in order):
//!
//! ```text
//! { "<id>": { "first_used": "YYYY-MM-DDTHH:MM:SSZ", "last_used": "…",
//!             "castaway": "0.1.0", "code_fingerprint": "<16 hex>",
//!             "git_commit": "…", "cpu": "…", "cores": 2, "os": "…",
//!             "rustc": "…", "backend_crates": "…", "milp_backends": "…" } }
//! ```
//!
//! `first_used` and `last_used` are the start times (UTC) of the first and
//! the last invocation that wrote rows in that environment; they are not part
//! of the id, so the shards of one job on one kind of machine share one id.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

/// The file of a folder's environments.
pub const ENVIRONMENTS_FILE: &str = "environments.json";

/// The column of a row naming its environment.
pub const ENV_COLUMN: &str = "env";

/// What made a row: the build and the machine.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Environment {
    /// The castaway version.
    pub castaway: String,
    /// The code fingerprint of the build ([`crate::fingerprint`]).
    pub code_fingerprint: String,
    /// `git rev-parse HEAD` in the working folder at run time, with
    /// " (working tree modified)" for a dirty tree.
    pub git_commit: String,
    /// CPU model.
    pub cpu: String,
    /// Cores available to the process.
    pub cores: u64,
    /// Operating system, architecture and kernel.
    pub os: String,
    /// `rustc --version` on PATH at run time.
    pub rustc: String,
    /// Versions of the solver-backend crates in the build's `Cargo.lock`.
    pub backend_crates: String,
    /// MILP backends compiled in.
    pub milp_backends: String,
}

/// An environment with the times it was used, as stored in `environments.json`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Record {
    pub first_used: String,
    pub last_used: String,
    #[serde(flatten)]
    pub env: Environment,
}

/// The environments of a folder, by id.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Environments(pub BTreeMap<String, Record>);

fn command(program: &str, args: &[&str]) -> Option<String> {
    let out = std::process::Command::new(program)
        .args(args)
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
        .filter(|s| !s.is_empty())
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

fn os_text() -> String {
    let os = std::fs::read_to_string("/etc/os-release")
        .ok()
        .and_then(|t| {
            t.lines()
                .find_map(|l| l.strip_prefix("PRETTY_NAME="))
                .map(|v| v.trim_matches('"').to_string())
        })
        .unwrap_or_else(|| std::env::consts::OS.to_string());
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map(|s| format!(", kernel {}", s.trim()))
        .unwrap_or_default();
    format!(
        "{os} ({} {}{kernel})",
        std::env::consts::OS,
        std::env::consts::ARCH
    )
}

fn git_commit() -> String {
    match command("git", &["rev-parse", "HEAD"]) {
        Some(c) => {
            let dirty = command("git", &["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            format!(
                "{c}{}",
                if dirty {
                    " (working tree modified)"
                } else {
                    ""
                }
            )
        }
        None => "unknown (not in a git checkout)".into(),
    }
}

/// Crate versions pinned in the `Cargo.lock` this binary was built with.
const CARGO_LOCK: &str = include_str!("../Cargo.lock");

/// The version of `package` in the build's `Cargo.lock`, if locked.
pub fn locked_version(package: &str) -> Option<String> {
    let name_line = format!("name = \"{package}\"");
    let mut lines = CARGO_LOCK.lines();
    while let Some(l) = lines.next() {
        if l.trim() == name_line {
            let v = lines.next()?.trim();
            return v
                .strip_prefix("version = \"")
                .and_then(|s| s.strip_suffix('"'))
                .map(str::to_string);
        }
    }
    None
}

fn backend_crates() -> String {
    ["clarabel", "good_lp", "microlp", "coin_cbc", "highs"]
        .iter()
        .filter_map(|p| locked_version(p).map(|v| format!("{p} {v}")))
        .collect::<Vec<_>>()
        .join(", ")
}

fn milp_backends() -> String {
    let mut features = vec!["microlp"];
    if cfg!(feature = "cbc") {
        features.push("cbc");
    }
    if cfg!(feature = "highs") {
        features.push("highs");
    }
    features.join(", ")
}

impl Environment {
    /// The environment of this process (build and machine).
    pub fn collect() -> Environment {
        Environment {
            castaway: crate::fingerprint::VERSION.to_string(),
            code_fingerprint: crate::fingerprint::code_hash(),
            git_commit: git_commit(),
            cpu: cpu_model(),
            cores: std::thread::available_parallelism()
                .map(|n| n.get() as u64)
                .unwrap_or(1),
            os: os_text(),
            rustc: command("rustc", &["--version"]).unwrap_or_else(|| "unknown".into()),
            backend_crates: backend_crates(),
            milp_backends: milp_backends(),
        }
    }

    /// The short stable id: 8 hex digits of a 64-bit FNV-1a hash of the
    /// fields (name, NUL, value, NUL, in declaration order).
    pub fn id(&self) -> String {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for (name, value) in self.fields() {
            let bytes = name.as_bytes().iter().chain(&[0]);
            for &b in bytes.chain(value.as_bytes()).chain(&[0]) {
                h ^= u64::from(b);
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        }
        format!("{:08x}", (h >> 32) ^ (h & 0xffff_ffff))
    }

    /// The fields with their report labels, in order.
    pub fn fields(&self) -> Vec<(&'static str, String)> {
        vec![
            ("castaway", self.castaway.clone()),
            (
                "code fingerprint (sources, solver files, Cargo.lock)",
                self.code_fingerprint.clone(),
            ),
            ("git commit (working folder)", self.git_commit.clone()),
            ("CPU", self.cpu.clone()),
            ("cores available", self.cores.to_string()),
            ("OS", self.os.clone()),
            ("rustc (on PATH)", self.rustc.clone()),
            ("solver backend crates", self.backend_crates.clone()),
            ("MILP backends compiled in", self.milp_backends.clone()),
        ]
    }
}

/// The current UTC time as `YYYY-MM-DDTHH:MM:SSZ`.
pub fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    utc_from_unix(secs)
}

/// Formats Unix seconds as `YYYY-MM-DDTHH:MM:SSZ` (civil-from-days, proleptic Gregorian).
pub fn utc_from_unix(secs: i64) -> String {
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// One invocation's environment: collected once at its start.
#[derive(Debug, Clone)]
pub struct Current {
    pub env: Environment,
    pub id: String,
    pub started: String,
}

impl Current {
    /// This process's environment, now.
    pub fn collect() -> Current {
        let env = Environment::collect();
        Current {
            id: env.id(),
            env,
            started: utc_now(),
        }
    }
}

impl Environments {
    /// Reads `dir/environments.json`; empty if the file is missing.
    ///
    /// # Errors
    /// An unreadable or malformed file, named, or an id that is not its
    /// environment's.
    pub fn read(dir: &Path) -> Result<Environments, String> {
        let path = dir.join(ENVIRONMENTS_FILE);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Ok(Environments::default())
            }
            Err(e) => return Err(format!("{}: {e}", path.display())),
        };
        let envs: Environments =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        for (id, r) in &envs.0 {
            if *id != r.env.id() {
                return Err(format!(
                    "{}: environment `{id}` has the fields of `{}` (edited by hand?)",
                    path.display(),
                    r.env.id()
                ));
            }
        }
        Ok(envs)
    }

    /// Writes `dir/environments.json` atomically.
    ///
    /// # Errors
    /// I/O errors.
    pub fn write(&self, dir: &Path) -> Result<(), crate::files::OutputError> {
        let mut bytes = serde_json::to_vec_pretty(self).unwrap_or_default();
        bytes.push(b'\n');
        crate::files::write_atomic(&dir.join(ENVIRONMENTS_FILE), &bytes)
    }

    /// Records that `current` wrote rows.
    pub fn register(&mut self, current: &Current) {
        let r = self.0.entry(current.id.clone()).or_insert_with(|| Record {
            first_used: current.started.clone(),
            last_used: current.started.clone(),
            env: current.env.clone(),
        });
        r.first_used = r.first_used.clone().min(current.started.clone());
        r.last_used = r.last_used.clone().max(current.started.clone());
    }

    /// Adds the environments of `other` (merge): the union, with the
    /// earliest first and the latest last use.
    pub fn absorb(&mut self, other: &Environments) {
        for (id, r) in &other.0 {
            match self.0.get_mut(id) {
                Some(mine) => {
                    mine.first_used = mine.first_used.clone().min(r.first_used.clone());
                    mine.last_used = mine.last_used.clone().max(r.last_used.clone());
                }
                None => {
                    self.0.insert(id.clone(), r.clone());
                }
            }
        }
    }

    /// Only the environments named in `ids` (those of the rows kept).
    pub fn restricted<'a>(&self, ids: impl IntoIterator<Item = &'a str>) -> Environments {
        let keep: std::collections::BTreeSet<&str> = ids.into_iter().collect();
        Environments(
            self.0
                .iter()
                .filter(|(id, _)| keep.contains(id.as_str()))
                .map(|(id, r)| (id.clone(), r.clone()))
                .collect(),
        )
    }

    /// The report section's body: one column per environment the rows came
    /// from (`counts`: rows by `env` id; an empty id is a row written before
    /// environments were recorded), with its row count. `unit` names the rows.
    pub fn markdown(&self, counts: &BTreeMap<String, usize>, unit: &str) -> String {
        let t = self.table(counts, unit);
        let mut s = format!("{}\n\n", t.intro);
        let cell = |t: &str| t.replace('|', "\\|");
        let line = |s: &mut String, cells: &[String]| {
            s.push('|');
            for c in cells {
                s.push_str(&format!(" {} |", cell(c)));
            }
            s.push('\n');
        };
        s.push_str("| |");
        for h in &t.header[1..] {
            s.push_str(&format!(" {h} |"));
        }
        s.push_str(&format!("\n|{}\n", "---|".repeat(t.header.len())));
        for r in &t.rows {
            line(&mut s, r);
        }
        s
    }

    /// The same section as data, for a report document (issue 23): the
    /// sentence above the table, the header (an empty first cell, then each
    /// environment id as a code span) and one row per figure, the cells as
    /// plain text (a renderer escapes them).
    pub fn table(&self, counts: &BTreeMap<String, usize>, unit: &str) -> EnvironmentTable {
        let total: usize = counts.values().sum();
        let intro = format!(
            "The {total} {unit} of this folder were made in {} environment(s): the `{ENV_COLUMN}` column of each row names its environment, described in `{ENVIRONMENTS_FILE}`.",
            counts.len()
        );
        let ids: Vec<&String> = counts.keys().collect();
        let mut header = vec![String::new()];
        header.extend(ids.iter().map(|id| {
            if id.is_empty() {
                "not recorded".to_string()
            } else {
                format!("`{id}`")
            }
        }));
        let mut rows = Vec::new();
        let mut line = |label: &str, value: &dyn Fn(&str) -> String| {
            let mut r = vec![label.to_string()];
            r.extend(ids.iter().map(|id| value(id)));
            rows.push(r);
        };
        line(unit, &|id| counts[id].to_string());
        let rec = |id: &str| self.0.get(id);
        line("first and last use (UTC)", &|id| match rec(id) {
            Some(r) if r.first_used == r.last_used => r.first_used.clone(),
            Some(r) => format!("{} … {}", r.first_used, r.last_used),
            None => "not recorded".into(),
        });
        let labels = Environment::collect_labels();
        for (i, label) in labels.iter().enumerate() {
            line(label, &|id| match rec(id) {
                Some(r) => r.env.fields()[i].1.clone(),
                None => "not recorded".into(),
            });
        }
        EnvironmentTable {
            intro,
            header,
            rows,
        }
    }
}

/// [`Environments::table`]: the environment section of a report as text.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvironmentTable {
    /// One sentence (inline markdown: the column and file as code spans).
    pub intro: String,
    /// An empty cell, then one environment id per column (inline markdown).
    pub header: Vec<String>,
    /// A label, then one plain-text value per environment.
    pub rows: Vec<Vec<String>>,
}

impl Environment {
    /// The report labels of [`Environment::fields`].
    pub fn collect_labels() -> Vec<&'static str> {
        Environment {
            castaway: String::new(),
            code_fingerprint: String::new(),
            git_commit: String::new(),
            cpu: String::new(),
            cores: 0,
            os: String::new(),
            rustc: String::new(),
            backend_crates: String::new(),
            milp_backends: String::new(),
        }
        .fields()
        .into_iter()
        .map(|(l, _)| l)
        .collect()
    }
}

/// Row counts by environment id.
pub fn count<'a>(ids: impl IntoIterator<Item = &'a str>) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for id in ids {
        *m.entry(id.to_string()).or_insert(0) += 1;
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Environment {
        Environment {
            castaway: "0.1.0".into(),
            code_fingerprint: "0123456789abcdef".into(),
            git_commit: "abc".into(),
            cpu: "CPU A".into(),
            cores: 2,
            os: "Linux".into(),
            rustc: "rustc 1".into(),
            backend_crates: "clarabel 0.1".into(),
            milp_backends: "microlp".into(),
        }
    }

    #[test]
    fn the_id_is_stable_and_depends_on_every_field() {
        let a = sample();
        assert_eq!(a.id().len(), 8);
        assert_eq!(a.id(), sample().id());
        let mut b = sample();
        b.cores = 3;
        assert_ne!(a.id(), b.id());
        let mut c = sample();
        c.milp_backends = "microlp, cbc".into();
        assert_ne!(a.id(), c.id());
        // Moving text from one field to the next changes the id.
        let mut d = sample();
        d.cpu = "CPU".into();
        d.os = " ALinux".into();
        assert_ne!(a.id(), d.id());
    }

    #[test]
    fn environments_round_trip_merge_and_list_every_source() {
        let dir = tempfile::tempdir().unwrap();
        let a = Current {
            env: sample(),
            id: sample().id(),
            started: "2026-01-02T00:00:00Z".into(),
        };
        let mut other = sample();
        other.cpu = "CPU B".into();
        let b = Current {
            id: other.id(),
            env: other,
            started: "2026-01-01T00:00:00Z".into(),
        };
        let mut envs = Environments::default();
        envs.register(&a);
        envs.write(dir.path()).unwrap();
        let back = Environments::read(dir.path()).unwrap();
        assert_eq!(back, envs);
        let mut second = Environments::default();
        second.register(&b);
        second.register(&Current {
            started: "2026-01-03T00:00:00Z".into(),
            ..a.clone()
        });
        envs.absorb(&second);
        assert_eq!(envs.0.len(), 2);
        assert_eq!(envs.0[&a.id].last_used, "2026-01-03T00:00:00Z");
        assert_eq!(envs.0[&a.id].first_used, "2026-01-02T00:00:00Z");
        let counts = count([a.id.as_str(), b.id.as_str(), a.id.as_str()]);
        let md = envs.markdown(&counts, "missions");
        assert!(md.contains("CPU A") && md.contains("CPU B"), "{md}");
        assert!(md.contains("| missions | 2 | 1 |") || md.contains("| missions | 1 | 2 |"));
        assert!(md.contains("The 3 missions"));
        // A hand-edited record is refused.
        let mut edited = envs.clone();
        edited.0.get_mut(&a.id).unwrap().env.cores = 64;
        edited.write(dir.path()).unwrap();
        assert!(Environments::read(dir.path())
            .unwrap_err()
            .contains("edited"));
    }
}
