//! `castaway check` prints everything it resolves: every field of the
//! resolved scenario (optional ones left unset as `# key = none`), the
//! `[faults]` table even without a fault, and the seed of every named random
//! stream (derived ones as `# name = seed (derived)`), compactly (arrays on one
//! line), and what it prints parses back to the same scenario.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

use castaway::rng::Stream;
use castaway::scenario::Scenario;

fn check(file: &Path) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_castaway"))
        .arg("check")
        .arg(file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// The dotted key paths of a TOML or JSON-like tree (tables descend, arrays
/// are leaves).
fn paths_of(v: &serde_json::Value, prefix: &str, out: &mut BTreeSet<String>) {
    let join = |k: &str| {
        if prefix.is_empty() {
            k.to_string()
        } else {
            format!("{prefix}.{k}")
        }
    };
    match v {
        serde_json::Value::Object(map) => {
            for (k, x) in map {
                let p = join(k);
                // An array (of tables too, where an empty one has no keys)
                // is one leaf: its values are checked by the round trip.
                match x {
                    serde_json::Value::Object(_) => paths_of(x, &p, out),
                    _ => {
                        out.insert(p);
                    }
                }
            }
        }
        _ => {
            out.insert(prefix.to_string());
        }
    }
}

/// The key paths `check` printed: its TOML values and its `# key = …`
/// comment lines (in the table they follow).
fn printed_paths(text: &str) -> BTreeSet<String> {
    let table: toml::Table = toml::from_str(text).unwrap();
    let mut out = BTreeSet::new();
    paths_of(&serde_json::to_value(&table).unwrap(), "", &mut out);
    let mut section = String::new();
    for line in text.lines() {
        if let Some(h) = line.strip_prefix('[') {
            section = h.trim_matches(|c| c == '[' || c == ']').to_string();
        } else if let Some((key, _)) = line.strip_prefix("# ").and_then(|c| c.split_once(" = ")) {
            out.insert(format!("{section}.{key}"));
        }
    }
    out
}

/// A scenario that sets every optional field, so that its resolved form
/// holds every key there is.
fn full_scenario(dir: &Path) -> std::path::PathBuf {
    let replay = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/replay/wind-drift-300.csv");
    let mut text = format!(
        "name = \"full\"\n[time]\nsteps = 50\n[castaways]\nreplay = {:?}\n\
         [planning]\nmax_evaluations = 1000\n\
         [faults]\ndropouts = [{{ agent = 1, step = 20 }}]\ndropout_probability = 0.01\n\
         comm_loss = [{{ agent = 0, from = 5, to = 9 }}]\n[seeds]\nmaster = 3\n",
        replay.to_str().unwrap()
    );
    for (i, s) in Stream::ALL.iter().enumerate() {
        text.push_str(&format!("{} = {}\n", s.name(), 100 + i));
    }
    let path = dir.join("full.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn check_prints_every_field_faults_and_every_streams_seed_compactly() {
    let dir = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let full = full_scenario(dir.path());
    let every_key = printed_paths(&check(&full));
    // The keys of the resolved scenario itself, every optional field set.
    let loaded = Scenario::load(&full).unwrap();
    let mut expected = BTreeSet::new();
    paths_of(
        &serde_json::to_value(&loaded.scenario).unwrap(),
        "",
        &mut expected,
    );
    assert!(
        expected.is_subset(&every_key),
        "missing: {:?}",
        expected.difference(&every_key).collect::<Vec<_>>()
    );
    for s in Stream::ALL {
        assert!(
            every_key.contains(&format!("seeds.{}", s.name())),
            "{}",
            s.name()
        );
    }
    for file in [
        full.clone(),
        root.join("scenarios/paper-showcase.toml"),
        root.join("scenarios/faults/paper-showcase-robust-dropout.toml"),
        root.join("scenarios/ten-drones-ten-castaways.toml"),
    ] {
        let text = check(&file);
        // Every key, set or not, whatever the file leaves out.
        assert_eq!(printed_paths(&text), every_key, "{}", file.display());
        // It is the scenario that `run` flies.
        let loaded = Scenario::load(&file).unwrap();
        let back = Scenario::from_toml_str(&text, "printed.toml").unwrap();
        assert_eq!(back, loaded.scenario, "{}", file.display());
        // Each stream's seed, set or derived, is the one the run uses.
        for s in Stream::ALL {
            let seed = loaded.scenario.seeds.seed_of(s);
            let field = format!("\n{} = {seed}\n", s.name());
            let comment = format!("\n# {} = {seed} (derived)\n", s.name());
            assert!(
                text.contains(&field) || text.contains(&comment),
                "{} seed of {}",
                s.name(),
                file.display()
            );
        }
        // Compact: every line is a key, a table header, a comment or blank
        // (no array spread one number per line).
        for line in text.lines() {
            assert!(
                line.is_empty()
                    || line.starts_with('#')
                    || line.starts_with('[')
                    || line.contains(" = "),
                "{}: {line:?}",
                file.display()
            );
        }
    }
}
