//! The `castaway` command line.
//!
//! Exit codes: 0 success, 2 bad input (a scenario, solver or experiment file, or
//! an argument, that does not parse or holds an impossible value), 1 any other
//! failure.

use std::path::{Path, PathBuf};

use clap::{Parser, Subcommand};

use crate::error::Error;
use crate::planners::SolverConfig;
use crate::scenario::{seed_steps_overrides, Scenario};
use crate::sim::{run_mission, MissionOptions};

#[derive(Debug, Parser)]
#[command(
    name = "castaway",
    version,
    about = "Benchmark harness for UAV-swarm castaway-tracking planners"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run one closed-loop mission and write its CSV files, summary and plots.
    Run(RunArgs),
    /// Validate a scenario and print it fully resolved (every default filled in).
    Check(CheckArgs),
    /// Write a scenario's ground-truth castaway tracks as a replay CSV (step,target,x,y,z).
    Truth(TruthArgs),
    /// Frozen instances: `castaway instances extract`.
    Instances(crate::instances::InstancesArgs),
    /// Solve every frozen instance with every listed solver and write instances.csv, report.md and index.html.
    Solve(crate::solve::SolveArgs),
    /// Scenarios × solvers × seeds; writes runs.csv, timing.csv, report.md and index.html (resumable).
    Compare(crate::experiment::compare::CompareArgs),
    /// Run an experiment grid (C × N × fields × seeds) for one solver; resumable and shardable.
    Sweep(crate::experiment::sweep::SweepArgs),
    /// Merge the output folders of sharded sweeps (or comparisons) into one.
    Merge(crate::experiment::merge::MergeArgs),
}

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Scenario file (TOML).
    pub scenario: PathBuf,
    /// Solver: a name in the solvers folder or built in (bnb, exhaustive, greedy, centroid, …), or a TOML file.
    /// The default, bnb, returns exhaustive's plan, about 3.5× faster at K = 3 (results/solve/).
    #[arg(long, default_value = "bnb")]
    pub solver: String,
    /// Overrides the scenario's `seeds.master` (0 ..= 2^63 − 1).
    #[arg(long, value_parser = clap::value_parser!(u64).range(0..=i64::MAX as u64))]
    pub seed: Option<u64>,
    /// Overrides the scenario's `time.steps`.
    #[arg(long)]
    pub steps: Option<u64>,
    /// Output folder.
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    /// Folder of named solver configurations.
    #[arg(long, default_value = "solvers")]
    pub solvers_dir: PathBuf,
    /// Write only summary.json (the whole mission's metrics): no per-step
    /// files (agents, targets, measurements, solves, plans), plots or page,
    /// and no per-step rows kept while the mission flies. For scripted
    /// sweeps of large crowds that need only the summaries.
    #[arg(long)]
    pub summary_only: bool,
}

#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// Scenario file (TOML).
    pub scenario: PathBuf,
}

#[derive(Debug, clap::Args)]
pub struct TruthArgs {
    /// Scenario file (TOML).
    pub scenario: PathBuf,
    /// Overrides the scenario's `seeds.master` (0 ..= 2^63 − 1).
    #[arg(long, value_parser = clap::value_parser!(u64).range(0..=i64::MAX as u64))]
    pub seed: Option<u64>,
    /// Overrides the scenario's `time.steps`.
    #[arg(long)]
    pub steps: Option<u64>,
    /// Output CSV file.
    #[arg(long)]
    pub out: PathBuf,
}

/// The exit code of a failed command: 2 for bad input
/// ([`Error::Input`]), 1 for any other failure ([`Error::Runtime`]). The
/// command line is the only layer that maps errors to exit codes.
pub fn exit_code(e: &Error) -> i32 {
    match e {
        Error::Input(_) => 2,
        Error::Runtime(_) => 1,
    }
}

pub use crate::progress::LazyProgress;

fn run(args: &RunArgs) -> Result<(), Error> {
    let overrides = seed_steps_overrides(args.seed, args.steps);
    let loaded = Scenario::load_with_overrides(&args.scenario, &overrides)?;
    let solver = SolverConfig::resolve(&args.solver, &args.solvers_dir)?;
    let steps = loaded.scenario.steps() as u64;
    let progress = std::rc::Rc::new(std::cell::RefCell::new(LazyProgress::new(
        steps,
        &format!("{} × {}", loaded.scenario.name, solver.name),
    )));
    let p2 = progress.clone();
    // External planners log beside the mission folder while it flies; the
    // logs join it when it is written.
    let logs =
        crate::output::mission_log_staging(&args.out).map_err(|e| Error::Runtime(e.into()))?;
    let planners = crate::planners::PlannerEnv::new(Some(logs.clone()));
    let opts = MissionOptions {
        record: !args.summary_only,
        on_step: Some(Box::new(move |s, _| p2.borrow_mut().set(s as u64))),
        planners: planners.clone(),
        ..MissionOptions::default()
    };
    let out = run_mission(&loaded, &solver, opts).map_err(|e| Error::Runtime(e.into()))?;
    progress.borrow_mut().finish();
    for (name, o) in planners.overheads() {
        eprintln!(
            "external planner `{name}`: protocol overhead {:.1} µs per solve, {:.1} µs per evaluation callback (null round trips; pipe_us and child_cpu_us in solves.csv)",
            o.solve_us, o.message_us
        );
    }
    drop(planners); // shuts the external planners down, completing their logs
    let written =
        crate::output::write_mission_replacing_with_logs(&args.out, &out, &solver, Some(&logs));
    let _ = std::fs::remove_dir_all(&logs);
    written?;
    let m = &out.metrics;
    let lost = if m.lost_final_targets.is_empty() {
        "0".to_string()
    } else {
        format!(
            "{} (target{} {})",
            m.lost_final,
            if m.lost_final > 1 { "s" } else { "" },
            m.lost_final_targets
                .iter()
                .map(|j| j.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    println!(
        "{} × {} (seed {}): avg tr(P) {:.4}, median tr(P) {:.4} (floor ratio {:.2}), RMSE {:.3} m, lost at the end {lost}, lost {:.1} % of target-steps, mean GOSPA {:.3} m, min separation {}, solve median {:.0} µs, fallbacks {} → {}",
        out.scenario.name,
        solver.name,
        out.scenario.seeds.master,
        m.avg_trace,
        m.median_trace,
        m.floor_ratio,
        m.rmse,
        100.0 * m.lost_fraction,
        m.gospa,
        m.min_separation.map(|d| format!("{d:.2} m")).unwrap_or_else(|| "n/a".into()),
        m.solve_time_us.median,
        m.fallbacks,
        args.out.display()
    );
    Ok(())
}

fn check(args: &CheckArgs) -> Result<(), Error> {
    let loaded = Scenario::load(&args.scenario)?;
    print!("{}", loaded.scenario.resolved_toml());
    eprintln!("{}: ok", display(&args.scenario));
    Ok(())
}

/// One row of a replay CSV.
#[derive(serde::Serialize)]
struct TruthRow {
    step: usize,
    target: usize,
    x: f64,
    y: f64,
    z: f64,
}

fn truth(args: &TruthArgs) -> Result<(), Error> {
    let loaded = Scenario::load_with_overrides(
        &args.scenario,
        &seed_steps_overrides(args.seed, args.steps),
    )?;
    let tracks = loaded.scenario.truth_trajectories(loaded.replay.as_ref());
    let rows: Vec<TruthRow> = tracks
        .iter()
        .enumerate()
        .flat_map(|(step, row)| {
            row.iter().enumerate().map(move |(target, p)| TruthRow {
                step,
                target,
                x: p[0],
                y: p[1],
                z: p[2],
            })
        })
        .collect();
    // The output's folder is created like every other command's `--out`.
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        crate::files::create_folder(dir).map_err(|e| Error::Runtime(e.into()))?;
    }
    crate::files::write_csv(&args.out, &rows).map_err(|e| Error::Runtime(e.into()))?;
    eprintln!("{} rows → {}", rows.len(), display(&args.out));
    Ok(())
}

fn display(p: &Path) -> String {
    p.display().to_string()
}

/// Runs a parsed command line.
///
/// # Errors
/// [`Error`], which main maps to an exit code with [`exit_code`].
pub fn dispatch(cli: Cli) -> Result<(), Error> {
    match cli.command {
        Command::Run(a) => run(&a),
        Command::Check(a) => check(&a),
        Command::Truth(a) => truth(&a),
        Command::Instances(a) => match a.command {
            crate::instances::InstancesCommand::Extract(e) => crate::instances::extract_command(&e),
        },
        Command::Solve(a) => {
            crate::files::with_locked_folder(&a.out, || crate::solve::solve_command(&a))
        }
        Command::Compare(a) => {
            crate::files::with_locked_folder(&a.out, || crate::experiment::compare::run(&a))
        }
        Command::Sweep(a) => crate::experiment::sweep::run(&a),
        Command::Merge(a) => {
            crate::files::with_locked_folder(&a.out, || crate::experiment::merge::run(&a))
        }
    }
}
