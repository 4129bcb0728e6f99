//! The run folder's `index.html` (issue 23): its mission replay holds the
//! log's numbers (within the rounding of `src/report/replay.rs`), and a
//! scenario with a hostile name and description yields a page with only the
//! page's own script elements and the text escaped.

use std::path::Path;
use std::process::Command;

use serde_json::Value;

fn run(scenario: &Path, steps: &str, out: &Path) {
    let o = Command::new(env!("CARGO_BIN_EXE_castaway"))
        .args(["run", scenario.to_str().unwrap(), "--steps", steps])
        .args(["--solver", "greedy", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The text of the page's replay data element.
fn replay_json(html: &str) -> String {
    let open = "<script type=\"application/json\" id=\"replay-data\"";
    let i = html.find(open).expect("the replay data element");
    let i = html[i..].find('>').unwrap() + i + 1;
    let j = html[i..].find("</script>").unwrap() + i;
    html[i..j].to_string()
}

fn records(path: &Path) -> Vec<csv::StringRecord> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let h = r.headers().unwrap().clone();
    let mut out = vec![h];
    out.extend(r.records().map(|x| x.unwrap()));
    out
}

/// Column `name` of `row` (header in `rows[0]`) as f64.
fn col(rows: &[csv::StringRecord], row: &csv::StringRecord, name: &str) -> f64 {
    let i = rows[0].iter().position(|h| h == name).unwrap();
    row[i].parse().unwrap()
}

fn close(json: &Value, want: f64, tol: f64, what: &str) {
    let got = json
        .as_f64()
        .unwrap_or_else(|| panic!("{what}: {json} is no number"));
    assert!((got - want).abs() <= tol, "{what}: {got} vs {want}");
}

#[test]
fn the_replay_holds_the_logs_numbers_within_rounding() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    run(
        Path::new("scenarios/three-drones-five-castaways.toml"),
        "40",
        &out,
    );
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    let d: Value = serde_json::from_str(&replay_json(&html)).unwrap();
    assert_eq!(
        (d["last"].as_u64(), d["stride"].as_u64()),
        (Some(40), Some(1))
    );
    let pos = 0.005 + 1e-9;
    let agents = records(&out.join("agents.csv"));
    for r in &agents[1..] {
        let (a, s) = (
            col(&agents, r, "agent") as usize,
            col(&agents, r, "step") as usize,
        );
        for axis in ["x", "y", "z"] {
            close(&d["agents"][a][axis][s], col(&agents, r, axis), pos, axis);
        }
    }
    let targets = records(&out.join("targets.csv"));
    let mut trace = [0.0f64; 41];
    let mut lost = [0u64; 41];
    for r in &targets[1..] {
        let (j, s) = (
            col(&targets, r, "target") as usize,
            col(&targets, r, "step") as usize,
        );
        let t = &d["targets"][j];
        for (key, name) in [
            ("xt", "x_true"),
            ("yt", "y_true"),
            ("xe", "x_est"),
            ("ye", "y_est"),
        ] {
            close(&t[key][s], col(&targets, r, name), pos, key);
        }
        for (k, name) in ["p_xx", "p_xy", "p_yy"].into_iter().enumerate() {
            let want = col(&targets, r, name);
            close(&t["p"][3 * s + k], want, 5e-3 * want.abs() + 1e-12, name);
        }
        let error = (col(&targets, r, "x_est") - col(&targets, r, "x_true"))
            .hypot(col(&targets, r, "y_est") - col(&targets, r, "y_true"));
        let is_lost =
            castaway::metrics::is_lost(col(&targets, r, "p_xx") + col(&targets, r, "p_yy"), error);
        let flag = t["lost"].as_str().unwrap().as_bytes()[s];
        assert_eq!(flag == b'1', is_lost, "lost flag of target {j} at step {s}");
        trace[s] += col(&targets, r, "trace_p");
        lost[s] += u64::from(is_lost);
    }
    for s in 0..=40 {
        close(&d["trace"][s], trace[s], 5e-4 * trace[s], "trace");
        assert_eq!(d["lostCount"][s].as_u64(), Some(lost[s]));
    }
    // Detections: the rows of measurements.csv, in order, at their frames.
    let meas = records(&out.join("measurements.csv"));
    let det: Vec<f64> = d["det"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|f| f.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()))
        .collect();
    assert_eq!(det.len(), 5 * (meas.len() - 1));
    assert!(!det.is_empty(), "the mission detects something");
    for (k, r) in meas[1..].iter().enumerate() {
        let got = &det[5 * k..5 * k + 5];
        assert_eq!(got[0], col(&meas, r, "step"));
        assert_eq!(got[1], col(&meas, r, "agent"));
        assert_eq!(got[2], col(&meas, r, "target"));
        assert!((got[3] - col(&meas, r, "y_x")).abs() <= pos);
        assert!((got[4] - col(&meas, r, "y_y")).abs() <= pos);
    }
    // Plans: the applied rows of plans.csv, per step and drone.
    let plans = records(&out.join("plans.csv"));
    let kind = plans[0].iter().position(|h| h == "kind").unwrap();
    let mut n = 0;
    for r in plans[1..].iter().filter(|r| &r[kind] == "applied") {
        let (s, a, k) = (
            col(&plans, r, "step") as usize,
            col(&plans, r, "agent"),
            col(&plans, r, "k") as usize,
        );
        let path = d["plans"][s]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p[0].as_f64() == Some(a))
            .unwrap_or_else(|| panic!("the plan of drone {a} at step {s}"));
        close(&path[1 + 2 * k], col(&plans, r, "x"), pos, "plan x");
        close(&path[2 + 2 * k], col(&plans, r, "y"), pos, "plan y");
        n += 1;
    }
    assert!(n > 0);
}

const HOSTILE_NAME: &str = "<script>alert(1)</script>";
const HOSTILE_DESCRIPTION: &str =
    "\"quoted\" 'single' </script><img src=x onerror=alert(2)> & é 漢字 \u{2028}";

#[test]
fn a_hostile_scenario_is_text_on_the_page() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("hostile.toml");
    let toml = format!(
        "name = {}\ndescription = {}\n[castaways]\ncount = 2\n[fleet]\ncount = 1\n",
        serde_json::to_string(HOSTILE_NAME).unwrap(),
        serde_json::to_string(HOSTILE_DESCRIPTION).unwrap()
    );
    std::fs::write(&scenario, toml).unwrap();
    let out = dir.path().join("run");
    run(&scenario, "5", &out);
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    // The page's own script elements: the report's, the replay's data and
    // the replay's script. Nothing else opens or closes one.
    assert_eq!(html.matches("<script").count(), 3, "script elements");
    assert_eq!(html.matches("</script").count(), 3, "script ends");
    assert_eq!(html.matches("<script>").count(), 2);
    assert!(!html.contains("<img src=x"), "an injected element");
    assert!(html.contains("&lt;script&gt;alert(1)&lt;/script&gt;"));
    assert!(html.contains("&quot;quoted&quot; &#39;single&#39;"));
    assert!(html.contains("é 漢字"));
    // The data holds no `<` at all, and the name comes back as written.
    let data = replay_json(&html);
    assert!(!data.contains('<') && !data.contains('>'), "{data}");
    let d: Value = serde_json::from_str(&data).unwrap();
    assert_eq!(d["name"].as_str(), Some(HOSTILE_NAME));
}
