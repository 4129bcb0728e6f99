//! The children of a run: [`PlannerEnv`] holds one pool per external solver;
//! a planner checks a *slot* (a child and its restart count) out of it while
//! it lives and gives it back when dropped, so children outlive planners and
//! serve the next mission or instance. Dropping the last handle on a pool
//! shuts its idle children down (`shutdown`, end of file on stdin, then a
//! kill after `grace_ms`).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};
use std::time::{Duration, Instant};

use serde::Serialize;

use super::process::{ChildError, ChildProcess, SpawnSpec};
use super::protocol::{self, quote, Incoming, Spent, WireBudget};
use super::ExternalSettings;
use crate::model::uav::Control;
use crate::planners::{Budget, Plan, PlanStatus, SolveStats};
use crate::problem::{Evaluator, Problem};

/// The protocol overhead of one solver's children, measured once per run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Overhead {
    /// Median round trip of a `ping` carrying the reference K = 5 problem (µs):
    /// the pipe's share of one solve.
    pub solve_us: f64,
    /// Median round trip of an empty `ping` (µs): the pipe's share of one
    /// evaluation callback.
    pub message_us: f64,
    /// Bytes of the reference problem's `ping` line.
    pub problem_bytes: usize,
}

/// Round trips timed per kind of `ping` (after [`PING_WARMUP`] untimed ones,
/// which a freshly started interpreter answers slowly).
pub const PING_SAMPLES: usize = 31;
pub const PING_WARMUP: usize = 10;

/// The reference problem of the overhead measurement: a frozen K = 5 instance
/// with 5 castaways and 3 drones (a 2.8 kB problem).
fn reference_problem() -> Option<&'static Problem> {
    static P: OnceLock<Option<Problem>> = OnceLock::new();
    P.get_or_init(|| {
        let text = include_str!("../../../scenarios/instances/k5-c05-n03-dense-t0010-a01.json");
        let v: serde_json::Value = serde_json::from_str(text).ok()?;
        serde_json::from_value(v.get("problem")?.clone()).ok()
    })
    .as_ref()
}

/// What building a planner may need from its run: the folder for the logs
/// of external planners and the run's pools of their processes. Cheap to
/// clone (one shared handle); the default has no log folder (stderr is
/// discarded) and its own pools.
#[derive(Clone, Default)]
pub struct PlannerEnv {
    inner: Arc<EnvInner>,
}

#[derive(Default)]
struct EnvInner {
    log_dir: Option<PathBuf>,
    pools: Mutex<Vec<Arc<SolverPool>>>,
}

impl std::fmt::Debug for PlannerEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlannerEnv")
            .field("log_dir", &self.inner.log_dir)
            .finish_non_exhaustive()
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl PlannerEnv {
    /// An environment whose external planners log to `log_dir` (created at
    /// the first start).
    pub fn new(log_dir: Option<PathBuf>) -> PlannerEnv {
        PlannerEnv {
            inner: Arc::new(EnvInner {
                log_dir,
                pools: Mutex::new(Vec::new()),
            }),
        }
    }

    pub fn log_dir(&self) -> Option<&Path> {
        self.inner.log_dir.as_deref()
    }

    fn pool(&self, solver: &str, settings: &ExternalSettings) -> Arc<SolverPool> {
        let mut pools = lock(&self.inner.pools);
        if let Some(p) = pools.iter().find(|p| {
            p.solver == solver && p.settings == *settings && p.spec == settings.spawn_spec()
        }) {
            return p.clone();
        }
        let p = Arc::new(SolverPool {
            solver: solver.to_string(),
            settings: settings.clone(),
            spec: settings.spawn_spec(),
            log_dir: self.inner.log_dir.clone(),
            idle: Mutex::new(Vec::new()),
            made: AtomicUsize::new(0),
            overhead: OnceLock::new(),
            pids: Mutex::new(Vec::new()),
        });
        pools.push(p.clone());
        p
    }

    /// A slot of `solver`'s pool: an idle one, or a new one whose child is
    /// started now.
    pub(super) fn checkout(&self, solver: &str, settings: &ExternalSettings) -> Checkout {
        let pool = self.pool(solver, settings);
        let mut slot = {
            let mut idle = lock(&pool.idle);
            // The lowest slot first, so logs fill in order.
            idle.sort_by_key(|s| std::cmp::Reverse(s.index));
            idle.pop()
        }
        .unwrap_or_else(|| pool.new_slot());
        SolverPool::open_account(&mut slot);
        pool.ensure_started(&mut slot);
        Checkout {
            pool,
            slot: Some(slot),
        }
    }

    /// The protocol overhead measured for each external solver of the run.
    pub fn overheads(&self) -> Vec<(String, Overhead)> {
        lock(&self.inner.pools)
            .iter()
            .filter_map(|p| p.overhead.get().map(|o| (p.solver.clone(), *o)))
            .collect()
    }

    /// Every child process started in this environment (for tests that
    /// check none is left).
    pub fn pids(&self) -> Vec<u32> {
        lock(&self.inner.pools)
            .iter()
            .flat_map(|p| lock(&p.pids).clone())
            .collect()
    }
}

/// One solver's children.
struct SolverPool {
    solver: String,
    settings: ExternalSettings,
    spec: SpawnSpec,
    log_dir: Option<PathBuf>,
    idle: Mutex<Vec<Slot>>,
    made: AtomicUsize,
    overhead: OnceLock<Overhead>,
    pids: Mutex<Vec<u32>>,
}

/// A child and its history. The restart account belongs to the planner
/// that has the slot checked out (one drone of one mission, or one instance
/// of `solve`), so which solves fail never depends on which planner used the
/// slot before, that is on `--jobs`.
struct Slot {
    index: usize,
    log: Option<PathBuf>,
    session: Option<Session>,
    /// Whether the current planner started a child of this slot (a later
    /// start is a restart).
    started_once: bool,
    restarts: i64,
    /// Why the last start failed, reported by the next solve.
    start_error: Option<String>,
    /// Set once the slot starts no child any more for the current planner,
    /// with the reason.
    gave_up: Option<String>,
    /// The start failure is one no retry can mend (a missing program, a
    /// protocol version mismatch): kept across planners.
    permanent: bool,
    /// The fault that last stopped a child of the current planner (named
    /// when the restarts are spent).
    last_fault: Option<String>,
    /// The child was started for an earlier planner: if it turns out to
    /// have exited before answering this planner's first solve, that solve
    /// is retried once on a fresh child (it would have had one, had the
    /// planner been the slot's first).
    inherited: bool,
}

struct Session {
    child: ChildProcess,
    next_id: u64,
    /// The outgoing message being written (reused).
    buf: Vec<u8>,
    /// `trace = true`: every message goes to the log.
    trace: bool,
}

impl Session {
    /// Writes `s.buf` before `deadline`.
    fn send(&mut self, deadline: Option<Instant>) -> Result<(), ChildError> {
        if self.trace {
            self.child.note(&format!(
                "> {}",
                String::from_utf8_lossy(&self.buf).trim_end()
            ));
        }
        self.child.send(&self.buf, deadline)
    }

    /// The next message, parsed (`Ok(Err(reason))`: a line that is none).
    fn recv(&mut self, deadline: Option<Instant>) -> Result<Result<Incoming, String>, ChildError> {
        let line = self.child.recv_line(deadline)?;
        let parsed = protocol::parse(line);
        if self.trace {
            let text = format!("< {}", String::from_utf8_lossy(line));
            self.child.note(&text);
        }
        Ok(parsed)
    }
}

/// A file name made of a solver name: ASCII letters, digits, `-`, `_`, `.`.
fn file_stem(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .take(80)
        .collect();
    if s.is_empty() || s.starts_with('.') {
        format!("_{s}")
    } else {
        s
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn millis(x: i64) -> Duration {
    Duration::from_millis(u64::try_from(x).unwrap_or(0))
}

/// A start that failed, and whether another try could help.
struct StartError {
    reason: String,
    permanent: bool,
}

impl SolverPool {
    fn new_slot(&self) -> Slot {
        let index = self.made.fetch_add(1, Ordering::Relaxed);
        Slot {
            index,
            log: self
                .log_dir
                .as_ref()
                .map(|d| d.join(format!("{}-{index}.log", file_stem(&self.solver)))),
            session: None,
            started_once: false,
            restarts: 0,
            start_error: None,
            gave_up: None,
            permanent: false,
            last_fault: None,
            inherited: false,
        }
    }

    /// Opens the slot's account for a new planner: no restarts spent, and a
    /// child already running is an inherited one.
    fn open_account(slot: &mut Slot) {
        slot.restarts = 0;
        slot.started_once = false;
        slot.start_error = None;
        slot.last_fault = None;
        if !slot.permanent {
            slot.gave_up = None;
        }
        slot.inherited = slot.session.is_some();
    }

    /// Starts the slot's child if it has none (a restart, counted, if one ran
    /// before); a failure is kept for the next solve to report.
    fn ensure_started(&self, slot: &mut Slot) {
        if slot.session.is_some() || slot.gave_up.is_some() || slot.start_error.is_some() {
            return;
        }
        if let Err(e) = self.start_counted(slot) {
            slot.start_error = Some(e);
        }
    }

    /// [`SolverPool::start`], counting a restart when a child ran before and
    /// giving up once `max_restarts` are spent.
    fn start_counted(&self, slot: &mut Slot) -> Result<(), String> {
        if slot.started_once {
            if slot.restarts >= self.settings.max_restarts {
                let reason = format!(
                    "the planner is not restarted: its max_restarts = {} restarts are spent{}{} \
                     (raise max_restarts in the solver file to allow more)",
                    self.settings.max_restarts,
                    slot.last_fault
                        .as_deref()
                        .map(|f| format!("; last fault: {f}"))
                        .unwrap_or_default(),
                    self.log_hint(slot)
                );
                slot.gave_up = Some(reason.clone());
                return Err(reason);
            }
            slot.restarts += 1;
        }
        slot.started_once = true;
        slot.inherited = false;
        match self.start(slot) {
            Ok(s) => {
                slot.session = Some(s);
                Ok(())
            }
            Err(e) => {
                let reason = format!("{}{}", e.reason, self.log_hint(slot));
                if e.permanent {
                    slot.gave_up = Some(format!("the planner is not restarted: {}", e.reason));
                    slot.permanent = true;
                }
                slot.last_fault = Some(e.reason);
                Err(reason)
            }
        }
    }

    fn log_hint(&self, slot: &Slot) -> String {
        match slot.log.as_ref().and_then(|p| p.file_name()) {
            Some(n) => format!(" (log: {})", n.to_string_lossy()),
            None => String::new(),
        }
    }

    /// Starts a child: spawn, `hello` both ways within `startup_timeout_ms`,
    /// and, once per run, the overhead measurement.
    fn start(&self, slot: &Slot) -> Result<Session, StartError> {
        let permanent = |reason: String| StartError {
            reason,
            permanent: true,
        };
        let transient = |reason: String| StartError {
            reason,
            permanent: false,
        };
        #[cfg(unix)]
        super::process::check_program(&self.spec.program)
            .map_err(|e| permanent(format!("cannot start: {e}")))?;
        let mut spec = self.spec.clone();
        spec.log.clone_from(&slot.log);
        let child = ChildProcess::spawn(&spec).map_err(transient)?;
        lock(&self.pids).push(child.pid());
        let mut s = Session {
            child,
            next_id: 1,
            buf: Vec::with_capacity(8 << 10),
            trace: self.settings.trace,
        };
        let deadline = Instant::now() + millis(self.settings.startup_timeout_ms);
        protocol::hello(&mut s.buf, &self.solver);
        let answer = s.send(Some(deadline)).and_then(|()| s.recv(Some(deadline)));
        let msg = match answer {
            Ok(Ok(m)) => m,
            Ok(Err(e)) => return Err(transient(format!("bad hello: {e}"))),
            Err(ChildError::Timeout) => {
                return Err(transient(format!(
                    "no hello within startup_timeout_ms = {} ms",
                    self.settings.startup_timeout_ms
                )))
            }
            Err(e) => return Err(transient(format!("failed to start: {e}"))),
        };
        if msg.kind != "hello" {
            return Err(transient(format!("answered {} to hello", quote(&msg.kind))));
        }
        if msg.protocol != Some(u64::from(protocol::PROTOCOL_VERSION)) {
            return Err(permanent(format!(
                "protocol version mismatch: the planner speaks {}, castaway speaks {}",
                msg.protocol.map_or("none".to_string(), |p| p.to_string()),
                protocol::PROTOCOL_VERSION
            )));
        }
        s.child.note(&format!(
            "hello from {} (protocol {})",
            quote(msg.name.as_deref().unwrap_or("")),
            protocol::PROTOCOL_VERSION
        ));
        if self.overhead.get().is_none() {
            let o = measure(&mut s, deadline).map_err(transient)?;
            s.child.note(&format!(
                "protocol overhead: {:.1} µs per solve round trip ({} B problem), {:.1} µs per callback round trip",
                o.solve_us, o.problem_bytes, o.message_us
            ));
            let _ = self.overhead.set(o);
        }
        s.child.cpu_reset();
        Ok(s)
    }
}

impl Drop for SolverPool {
    /// Shuts the idle children down: `shutdown` and end of file on stdin,
    /// then a kill of what is still running after `grace_ms`.
    fn drop(&mut self) {
        let mut slots = std::mem::take(&mut *lock(&self.idle));
        let mut farewell = Vec::new();
        protocol::shutdown(&mut farewell);
        for s in slots.iter_mut().filter_map(|s| s.session.as_mut()) {
            if s.trace {
                s.child.note(&format!(
                    "> {}",
                    String::from_utf8_lossy(&farewell).trim_end()
                ));
            }
            s.child.close_stdin(&farewell);
        }
        let until = Instant::now() + millis(self.settings.grace_ms);
        loop {
            let mut running = 0;
            for s in slots.iter_mut().filter_map(|s| s.session.as_mut()) {
                running += usize::from(!s.child.try_reap());
            }
            if running == 0 || Instant::now() >= until {
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        for s in slots.iter().filter_map(|s| s.session.as_ref()) {
            s.child.note("shut down");
        }
        // Dropping the sessions kills whatever is left and reaps it.
    }
}

/// Times `ping` round trips: with the reference problem, and empty.
fn measure(s: &mut Session, deadline: Instant) -> Result<Overhead, String> {
    let problem = reference_problem();
    let mut medians = [0.0; 2];
    let mut problem_bytes = 0;
    for (m, with_problem) in medians.iter_mut().zip([true, false]) {
        let mut times = Vec::with_capacity(PING_SAMPLES);
        for i in 0..PING_WARMUP + PING_SAMPLES {
            let id = s.next_id;
            s.next_id += 1;
            // Timed from the serialisation on, as a solve is.
            let t = Instant::now();
            s.buf.clear();
            protocol::ping(&mut s.buf, id, problem.filter(|_| with_problem));
            if with_problem {
                problem_bytes = s.buf.len();
            }
            let reply = s
                .send(Some(deadline))
                .and_then(|()| s.recv(Some(deadline)))
                .map_err(|e| format!("no answer to ping: {e}"))?
                .map_err(|e| format!("bad answer to ping: {e}"))?;
            let elapsed = t.elapsed();
            if reply.kind != "pong" || reply.id != Some(id) {
                return Err(format!(
                    "answered {} with id {:?} to ping {id} (expected pong)",
                    quote(&reply.kind),
                    reply.id
                ));
            }
            if i >= PING_WARMUP {
                times.push(elapsed.as_secs_f64() * 1e6);
            }
        }
        times.sort_by(f64::total_cmp);
        *m = times[times.len() / 2];
    }
    Ok(Overhead {
        solve_us: medians[0],
        message_us: medians[1],
        problem_bytes,
    })
}

/// A slot checked out by one planner; given back when dropped.
pub(super) struct Checkout {
    pool: Arc<SolverPool>,
    slot: Option<Slot>,
}

impl Drop for Checkout {
    fn drop(&mut self) {
        if let Some(s) = self.slot.take() {
            lock(&self.pool.idle).push(s);
        }
    }
}

/// The best feasible plan the planner evaluated (what a cut solve returns).
struct Incumbent {
    controls: Vec<Control>,
    objective: f64,
    pursuit: f64,
}

/// Why a solve did not end in a plan.
struct Fault {
    reason: String,
    /// The child's state is unknown: kill it (restart at the next solve).
    kill: bool,
    /// The time limit passed (a cut solve returns its incumbent).
    timed_out: bool,
    /// The child had closed its pipe (exited).
    closed: bool,
}

impl Fault {
    fn kill(reason: String) -> Fault {
        Fault {
            reason,
            kill: true,
            timed_out: false,
            closed: false,
        }
    }
    fn keep(reason: String) -> Fault {
        Fault {
            reason,
            kill: false,
            timed_out: false,
            closed: false,
        }
    }
}

impl Checkout {
    /// One solve (see the module docs of [`super`]).
    ///
    /// # Errors
    /// The reason of a failed solve.
    pub fn solve(&mut self, ev: &Evaluator, budget: &Budget, seed: u64) -> Result<Plan, String> {
        let pool = &*self.pool;
        let Some(slot) = self.slot.as_mut() else {
            return Err("no planner process".into());
        };
        if let Some(e) = slot.start_error.take() {
            return Err(e);
        }
        if let Some(r) = &slot.gave_up {
            return Err(r.clone());
        }
        let mut shift = Duration::ZERO;
        if slot.session.is_none() {
            // Restarted after a fault of the previous solve; its start-up is
            // not charged to this solve's time limit.
            let t = Instant::now();
            pool.start_counted(slot)?;
            shift = t.elapsed();
        }
        let Some(session) = slot.session.as_mut() else {
            return Err("no planner process".into());
        };
        let mut state = SolveState::default();
        let mut result = exchange(session, pool, ev, budget, seed, shift, &mut state);
        if slot.inherited && result.as_ref().is_err_and(|f| f.closed) && state.calls == 0 {
            // The child of an earlier planner had gone before this planner's
            // first solve: retry once on a fresh child, uncounted.
            session.child.note(&format!(
                "exited before answering this planner's first solve ({}); a fresh child retries it",
                result.as_ref().err().map_or("", |f| f.reason.as_str())
            ));
            slot.session = None;
            let t = Instant::now();
            pool.start(slot)
                .map(|s| slot.session = Some(s))
                .map_err(|e| format!("{}{}", e.reason, pool.log_hint(slot)))?;
            slot.inherited = false;
            shift += t.elapsed();
            let Some(session) = slot.session.as_mut() else {
                return Err("no planner process".into());
            };
            state = SolveState::default();
            result = exchange(session, pool, ev, budget, seed, shift, &mut state);
        }
        slot.inherited = false;
        let Some(session) = slot.session.as_mut() else {
            return Err("no planner process".into());
        };
        // The child's CPU over this solve (also a failed one, so that the
        // next solve's lap starts here).
        let child_cpu = session.child.cpu_lap().map(|d| d.as_secs_f64() * 1e6);
        match result {
            Ok(mut plan) => {
                plan.stats.child_cpu_us = child_cpu;
                Ok(plan)
            }
            Err(fault) => {
                if fault.kill {
                    session.child.note(&format!("stopped: {}", fault.reason));
                    slot.session = None;
                    slot.last_fault = Some(fault.reason.clone());
                }
                let reason = format!("{}{}", fault.reason, pool.log_hint(slot));
                match (fault.timed_out, state.best) {
                    (true, Some(b)) => Ok(Plan {
                        controls: b.controls,
                        status: PlanStatus::TimeLimit,
                        objective: Some(b.objective),
                        stats: SolveStats {
                            evaluations: state.used,
                            child_cpu_us: child_cpu,
                            note: Some(format!("{reason}; the best plan it had evaluated flies")),
                            ..SolveStats::default()
                        },
                    }),
                    _ => Err(reason),
                }
            }
        }
    }
}

/// The harness's account of one solve.
#[derive(Default)]
struct SolveState {
    /// Evaluations the callbacks spent (K per evaluated call).
    used: u64,
    /// `evaluate` messages received.
    calls: u64,
    best: Option<Incumbent>,
}

/// The messages of one solve: `solve`, any number of `evaluate` /
/// `evaluation`, then `plan`.
fn exchange(
    s: &mut Session,
    pool: &SolverPool,
    ev: &Evaluator,
    budget: &Budget,
    seed: u64,
    shift: Duration,
    st: &mut SolveState,
) -> Result<Plan, Fault> {
    let settings = &pool.settings;
    let id = s.next_id;
    s.next_id += 1;
    let deadline = budget.deadline.map(|d| d + shift);
    let give_up = match deadline {
        Some(d) => d + millis(settings.grace_ms),
        None => Instant::now() + millis(settings.solve_timeout_ms),
    };
    let timeout = || Fault {
        reason: match budget.deadline {
            Some(_) => format!(
                "time limit: no plan {} ms after the time limit; the planner was stopped",
                settings.grace_ms
            ),
            None => format!(
                "no plan within solve_timeout_ms = {} ms; the planner was stopped",
                settings.solve_timeout_ms
            ),
        },
        kill: true,
        timed_out: true,
        closed: false,
    };
    let io_fault = |e: ChildError| match e {
        ChildError::Timeout => timeout(),
        ChildError::Closed(_) => Fault {
            closed: true,
            ..Fault::kill(e.to_string())
        },
        other => Fault::kill(other.to_string()),
    };
    let now = Instant::now();
    let wire = WireBudget {
        time_limit_ms: deadline.map(|d| ms(d.saturating_duration_since(now))),
        max_evaluations: budget.limits_work().then_some(budget.max_evaluations),
    };
    s.buf.clear();
    protocol::solve(&mut s.buf, id, ev.problem, wire, seed);
    s.send(Some(give_up)).map_err(io_fault)?;
    let k = ev.horizon();
    let msg = loop {
        let msg = s
            .recv(Some(give_up))
            .map_err(io_fault)?
            .map_err(Fault::kill)?;
        if msg.id != Some(id) {
            // The ids count the process's messages, so the row says only
            // what happened (the same whatever process served the solve).
            s.child.note(&format!(
                "answered id {} to solve {id}",
                msg.id.map_or("none".to_string(), |i| i.to_string())
            ));
            return Err(Fault::kill(
                "answered with an id that is not the solve's (both are in the log)".into(),
            ));
        }
        match msg.kind.as_str() {
            "evaluate" => {
                answer_evaluate(s, &msg, ev, budget, deadline, st);
                s.send(Some(give_up)).map_err(io_fault)?;
            }
            "plan" => break msg,
            other => {
                return Err(Fault::kill(format!(
                    "sent {} during solve {id} (expected evaluate or plan)",
                    quote(other)
                )))
            }
        }
    };
    // The pipe's share: one solve round trip and one per callback, at most
    // the exchange itself (the round trips are measured once, at the start).
    let exchange_us = now.elapsed().as_secs_f64() * 1e6;
    let stats = SolveStats {
        nodes: msg.nodes.unwrap_or(0),
        evaluations: st.used.saturating_add(msg.evaluations.unwrap_or(0)),
        pipe_us: pool
            .overhead
            .get()
            .map(|o| (o.solve_us + st.calls as f64 * o.message_us).min(exchange_us)),
        ..SolveStats::default()
    };
    plan_of(msg, ev.problem, k, stats)
}

/// Answers one `evaluate` into `s.buf`: the evaluator's verdict, or a
/// refusal (budget spent, malformed controls) that costs nothing.
fn answer_evaluate(
    s: &mut Session,
    msg: &Incoming,
    ev: &Evaluator,
    budget: &Budget,
    deadline: Option<Instant>,
    st: &mut SolveState,
) {
    st.calls += 1;
    let k = ev.horizon();
    let spent = |used: u64| Spent {
        used,
        left: budget
            .limits_work()
            .then(|| budget.max_evaluations.saturating_sub(used)),
        time_left_ms: deadline.map(|d| ms(d.saturating_duration_since(Instant::now()))),
    };
    s.buf.clear();
    let id = msg.id.unwrap_or(0);
    let controls = match msg.controls.as_deref().map(|c| protocol::controls(c, k)) {
        None => Err("an evaluate needs `controls`".to_string()),
        Some(c) => c,
    };
    match controls {
        Err(e) => protocol::evaluation_refused(&mut s.buf, id, &e, spent(st.used)),
        Ok(_) if budget.spent(st.used) => protocol::evaluation_refused(
            &mut s.buf,
            id,
            "budget exhausted: max_evaluations spent",
            spent(st.used),
        ),
        Ok(c) => {
            let e = ev.evaluate(&c);
            st.used += k as u64;
            let better = st
                .best
                .as_ref()
                .is_none_or(|b| Evaluator::better(e.objective, e.pursuit, b.objective, b.pursuit));
            if e.feasible && e.objective.is_finite() && better {
                st.best = Some(Incumbent {
                    controls: c,
                    objective: e.objective,
                    pursuit: e.pursuit,
                });
            }
            protocol::evaluation(&mut s.buf, id, &e, spent(st.used));
        }
    }
}

/// The plan a `plan` message describes; a malformed one is a fault that
/// keeps the child (the conversation is still in step).
fn plan_of(msg: Incoming, problem: &Problem, k: usize, stats: SolveStats) -> Result<Plan, Fault> {
    let status = match msg.status.as_deref() {
        Some("optimal") => PlanStatus::Optimal,
        Some("heuristic") => PlanStatus::Heuristic,
        Some("time_limit") => PlanStatus::TimeLimit,
        Some("infeasible") => PlanStatus::Infeasible,
        Some("unsupported") => {
            let mut p = Plan::unsupported(problem);
            p.stats = stats;
            return Ok(p);
        }
        Some("failed") => {
            return Err(Fault::keep(format!(
                "the planner reported a failure{}",
                msg.message
                    .as_deref()
                    .map(|m| format!(": {}", quote(m)))
                    .unwrap_or_default()
            )))
        }
        Some(other) => {
            return Err(Fault::keep(format!(
                "unknown status {} (expected optimal, heuristic, time_limit, infeasible, failed or unsupported)",
                quote(other)
            )))
        }
        None => return Err(Fault::keep("a plan needs `status`".into())),
    };
    let rows = msg
        .controls
        .ok_or_else(|| Fault::keep("a plan needs `controls`".into()))?;
    let controls =
        protocol::controls(&rows, k).map_err(|e| Fault::keep(format!("the plan has {e}")))?;
    Ok(Plan {
        controls,
        status,
        objective: msg.objective,
        stats,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_names_are_plain() {
        assert_eq!(file_stem("greedy-py"), "greedy-py");
        assert_eq!(file_stem("a/b c\n"), "a_b_c_");
        assert_eq!(file_stem(".."), "_..");
        assert_eq!(file_stem(""), "_");
    }

    #[test]
    fn the_reference_problem_loads() {
        let p = reference_problem().expect("reference problem");
        assert_eq!((p.horizon, p.targets.len(), p.others.len()), (5, 5, 2));
    }
}
