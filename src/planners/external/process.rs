//! One external planner process: started in its own process group, its stdin
//! and stdout pipes non-blocking and read and written with `poll` deadlines
//! (so a planner that hangs, or stops reading, never blocks castaway), its
//! stderr appended to a log file, and killed with its whole group when
//! dropped.
//!
//! **No orphans.** Every live child is registered; the first start installs a
//! handler of SIGINT, SIGTERM and SIGHUP (the `signal-hook` crate's iterator,
//! a thread, no unsafe code here) that kills every registered process group
//! and exits with 128 + the signal. Where util-linux `setpriv` is installed
//! (Linux), children are started through it with `--pdeathsig KILL` from one
//! long-lived spawner thread, so even a SIGKILL of castaway kills them
//! (the signal fires when the spawning thread dies, hence the one thread that
//! lives as long as the process). A planner must also exit at end of file on
//! its stdin (docs/EXTERNAL-PLANNERS.md), which covers the rest.
//!
//! **CPU time.** A child's own CPU time is the sum of the first field
//! (nanoseconds on a CPU) of `/proc/<pid>/task/*/schedstat` ([`CpuClock`]):
//! the files stay open and are re-read in place once per solve (about 3 µs
//! each here, where opening them anew costs about 30 µs), the list of threads
//! is refreshed every [`CPU_REFRESH`] solves; `None` where the files do not
//! exist.

use std::fs::{File, OpenOptions};
use std::io::{ErrorKind, Read, Write};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::mpsc::{channel, Sender};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use rustix::event::{poll, PollFd, PollFlags, Timespec};

use super::protocol::MAX_LINE_BYTES;

/// How to start a planner.
#[derive(Debug, Clone, PartialEq)]
pub struct SpawnSpec {
    /// The program: a path (resolved) or a bare name looked up on `PATH`.
    pub program: PathBuf,
    pub args: Vec<String>,
    /// The working directory (the solver file's folder), `None` for castaway's.
    pub cwd: Option<PathBuf>,
    pub env: Vec<(String, String)>,
    /// The log file stderr is appended to; `None` discards it.
    pub log: Option<PathBuf>,
}

/// Why talking to a child failed.
#[derive(Debug, Clone, PartialEq)]
pub enum ChildError {
    /// The deadline passed before the message was complete.
    Timeout,
    /// The child closed its end (exited, or closed the pipe); with its exit status if known.
    Closed(String),
    /// A line longer than [`MAX_LINE_BYTES`].
    LineTooLong,
    /// Any other I/O error.
    Io(String),
}

impl std::fmt::Display for ChildError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ChildError::Timeout => write!(f, "no answer before the deadline"),
            ChildError::Closed(s) => write!(f, "the planner closed its pipe ({s})"),
            ChildError::LineTooLong => write!(
                f,
                "a line longer than {} MiB (the protocol's limit)",
                MAX_LINE_BYTES >> 20
            ),
            ChildError::Io(e) => write!(f, "I/O error: {e}"),
        }
    }
}

/// The process groups of the live children (their pids: each leads its group).
static LIVE: Mutex<Vec<u32>> = Mutex::new(Vec::new());

fn live() -> std::sync::MutexGuard<'static, Vec<u32>> {
    LIVE.lock().unwrap_or_else(|p| p.into_inner())
}

/// Kills process group `pid` (and the process, should it have left its group).
fn kill_group(pid: u32) {
    if let Some(p) = i32::try_from(pid)
        .ok()
        .and_then(rustix::process::Pid::from_raw)
    {
        let _ = rustix::process::kill_process_group(p, rustix::process::Signal::KILL);
        let _ = rustix::process::kill_process(p, rustix::process::Signal::KILL);
    }
}

/// Installs, once, the handler that kills every live child on SIGINT, SIGTERM
/// or SIGHUP and then exits with 128 + the signal number.
fn install_signal_handler() {
    static INSTALLED: OnceLock<()> = OnceLock::new();
    INSTALLED.get_or_init(|| {
        use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
        let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) else {
            return;
        };
        let _ = std::thread::Builder::new()
            .name("castaway-signals".into())
            .spawn(move || {
                if let Some(sig) = signals.forever().next() {
                    for pid in live().iter() {
                        kill_group(*pid);
                    }
                    std::process::exit(128 + sig);
                }
            });
    });
}

/// `setpriv` if it can set the parent-death signal here (checked once).
fn setpriv() -> Option<&'static Path> {
    static SETPRIV: OnceLock<Option<PathBuf>> = OnceLock::new();
    SETPRIV
        .get_or_init(|| {
            let path = PathBuf::from("/usr/bin/setpriv");
            let ok = Command::new(&path)
                .args(["--pdeathsig", "KILL", "--", "true"])
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success());
            ok.then_some(path)
        })
        .as_deref()
}

type SpawnRequest = (Command, Sender<std::io::Result<Child>>);

/// Starts `cmd` on the one spawner thread, which lives as long as the
/// process (the parent-death signal is tied to the thread that forks).
fn spawn_on_spawner(cmd: Command) -> std::io::Result<Child> {
    static SPAWNER: OnceLock<Mutex<Sender<SpawnRequest>>> = OnceLock::new();
    let tx = SPAWNER.get_or_init(|| {
        let (tx, rx) = channel::<SpawnRequest>();
        let _ = std::thread::Builder::new()
            .name("castaway-spawner".into())
            .spawn(move || {
                for (mut cmd, reply) in rx {
                    let child = cmd.spawn();
                    if let Ok(c) = &child {
                        live().push(c.id());
                    }
                    let _ = reply.send(child);
                }
            });
        Mutex::new(tx)
    });
    let (reply_tx, reply_rx) = channel();
    let sent = tx
        .lock()
        .map_err(|_| std::io::Error::other("spawner lock poisoned"))?
        .send((cmd, reply_tx));
    if sent.is_err() {
        return Err(std::io::Error::other("the spawner thread is gone"));
    }
    reply_rx
        .recv()
        .map_err(|_| std::io::Error::other("the spawner thread is gone"))?
}

/// Whether `program` can be started: an existing file for a path, or a file
/// of that name on `PATH` for a bare name.
///
/// # Errors
/// Why not, naming the program.
pub fn check_program(program: &Path) -> Result<(), String> {
    let is_path = program.components().count() > 1 || program.is_absolute();
    if is_path {
        return if program.is_file() {
            Ok(())
        } else {
            Err(format!("program `{}` does not exist", program.display()))
        };
    }
    let path = std::env::var_os("PATH").unwrap_or_default();
    if std::env::split_paths(&path).any(|d| d.join(program).is_file()) {
        Ok(())
    } else {
        Err(format!("program `{}` is not on PATH", program.display()))
    }
}

/// A running planner and its pipes.
pub struct ChildProcess {
    child: Child,
    pid: u32,
    stdin: Option<ChildStdin>,
    stdout: ChildStdout,
    /// Bytes read and not yet returned live in `rbuf[start..filled]`.
    rbuf: Vec<u8>,
    start: usize,
    filled: usize,
    /// Where the search for the next newline resumes.
    scanned: usize,
    log: Option<PathBuf>,
    cpu: CpuClock,
}

impl ChildProcess {
    /// Starts the planner.
    ///
    /// # Errors
    /// A program that does not exist, a log that cannot be opened, a failed spawn.
    pub fn spawn(spec: &SpawnSpec) -> Result<ChildProcess, String> {
        check_program(&spec.program)?;
        let stderr = match &spec.log {
            Some(p) => {
                if let Some(dir) = p.parent() {
                    std::fs::create_dir_all(dir)
                        .map_err(|e| format!("cannot create the log folder: {e}"))?;
                }
                let f = OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(p)
                    .map_err(|e| format!("cannot open the log file: {e}"))?;
                Stdio::from(f)
            }
            None => Stdio::null(),
        };
        let mut cmd = match setpriv() {
            Some(sp) => {
                let mut c = Command::new(sp);
                c.args(["--pdeathsig", "KILL", "--"]).arg(&spec.program);
                c
            }
            None => Command::new(&spec.program),
        };
        cmd.args(&spec.args)
            .envs(spec.env.iter().map(|(k, v)| (k, v)))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(stderr)
            .process_group(0);
        if let Some(d) = &spec.cwd {
            cmd.current_dir(d);
        }
        install_signal_handler();
        let mut child = spawn_on_spawner(cmd)
            .map_err(|e| format!("cannot start `{}`: {e}", spec.program.display()))?;
        let pid = child.id();
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            kill_group(pid);
            let _ = child.wait();
            live().retain(|p| *p != pid);
            return Err("the planner's pipes were not created".into());
        };
        let nonblocking =
            rustix::io::ioctl_fionbio(&stdin, true).and(rustix::io::ioctl_fionbio(&stdout, true));
        let mut p = ChildProcess {
            child,
            pid,
            stdin: Some(stdin),
            stdout,
            rbuf: vec![0; 64 << 10],
            start: 0,
            filled: 0,
            scanned: 0,
            log: spec.log.clone(),
            cpu: CpuClock::new(pid),
        };
        if let Err(e) = nonblocking {
            p.kill();
            return Err(format!("cannot make the pipes non-blocking: {e}"));
        }
        p.note(&format!("started pid {pid}"));
        Ok(p)
    }

    pub fn pid(&self) -> u32 {
        self.pid
    }

    /// Appends a line of castaway's own to the log (`castaway: …`).
    pub fn note(&self, text: &str) {
        if let Some(p) = &self.log {
            if let Ok(mut f) = OpenOptions::new().append(true).open(p) {
                let _ = writeln!(f, "castaway: {text}");
            }
        }
    }

    /// Writes `bytes` completely before `deadline`.
    ///
    /// # Errors
    /// [`ChildError::Timeout`] when the child stops reading; [`ChildError::Closed`]
    /// when it has closed its stdin.
    pub fn send(&mut self, bytes: &[u8], deadline: Option<Instant>) -> Result<(), ChildError> {
        let mut off = 0;
        while off < bytes.len() {
            let Some(stdin) = self.stdin.as_mut() else {
                return Err(ChildError::Closed("stdin already closed".into()));
            };
            match stdin.write(&bytes[off..]) {
                Ok(0) => return Err(self.closed()),
                Ok(n) => off += n,
                Err(e) if e.kind() == ErrorKind::WouldBlock => {
                    wait_for(stdin, PollFlags::OUT, deadline)?;
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) if e.kind() == ErrorKind::BrokenPipe => return Err(self.closed()),
                Err(e) => return Err(ChildError::Io(e.to_string())),
            }
        }
        Ok(())
    }

    /// The next line (without its newline) read before `deadline`.
    ///
    /// # Errors
    /// [`ChildError::Timeout`], [`ChildError::Closed`] at end of file,
    /// [`ChildError::LineTooLong`].
    pub fn recv_line(&mut self, deadline: Option<Instant>) -> Result<&[u8], ChildError> {
        loop {
            if let Some(i) = self.rbuf[self.scanned..self.filled]
                .iter()
                .position(|&b| b == b'\n')
            {
                let end = self.scanned + i;
                let line = self.start..end;
                self.start = end + 1;
                self.scanned = self.start;
                return Ok(&self.rbuf[line]);
            }
            self.scanned = self.filled;
            if self.filled - self.start > MAX_LINE_BYTES {
                return Err(ChildError::LineTooLong);
            }
            self.make_room();
            // Nothing buffered yet: the answer is still on its way, so wait
            // for it before reading (one system call fewer than a read that
            // would find the pipe empty).
            if self.filled == self.start {
                wait_for(&self.stdout, PollFlags::IN, deadline)?;
            }
            match self.stdout.read(&mut self.rbuf[self.filled..]) {
                Ok(0) => return Err(self.closed()),
                Ok(n) => self.filled += n,
                Err(e) if e.kind() == ErrorKind::WouldBlock => {
                    wait_for(&self.stdout, PollFlags::IN, deadline)?;
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(ChildError::Io(e.to_string())),
            }
        }
    }

    /// Moves the unread bytes to the front and grows the buffer when full
    /// (up to one byte more than the longest line).
    fn make_room(&mut self) {
        if self.start > 0 {
            self.rbuf.copy_within(self.start..self.filled, 0);
            self.filled -= self.start;
            self.scanned -= self.start;
            self.start = 0;
        }
        if self.filled == self.rbuf.len() {
            let grown = (self.rbuf.len() * 2).min(MAX_LINE_BYTES + 2);
            self.rbuf.resize(grown, 0);
        }
    }

    /// The error of a closed pipe, with the exit status if the child has exited.
    fn closed(&mut self) -> ChildError {
        // The child may close its pipe a moment before it exits.
        let until = Instant::now() + Duration::from_millis(50);
        loop {
            match self.child.try_wait() {
                Ok(Some(status)) => return ChildError::Closed(format!("exited, {status}")),
                Ok(None) if Instant::now() < until => std::thread::sleep(Duration::from_millis(1)),
                Ok(None) => return ChildError::Closed("still running".into()),
                Err(e) => return ChildError::Closed(e.to_string()),
            }
        }
    }

    /// The child's CPU time since the last lap (see [`CpuClock`]).
    pub fn cpu_lap(&mut self) -> Option<Duration> {
        self.cpu.lap()
    }

    /// Lists the child's threads again and starts a CPU lap now (after its
    /// start-up, when an interpreter has made its threads).
    pub fn cpu_reset(&mut self) {
        self.cpu.reset();
    }

    /// Closes stdin (end of file for the planner) after writing `farewell`,
    /// without waiting.
    pub fn close_stdin(&mut self, farewell: &[u8]) {
        if !farewell.is_empty() {
            let _ = self.send(farewell, Some(Instant::now() + Duration::from_millis(100)));
        }
        self.stdin = None;
    }

    /// Whether the child has exited (and is reaped).
    pub fn try_reap(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(Some(_)))
    }

    /// Kills the child's process group and reaps the child.
    pub fn kill(&mut self) {
        self.stdin = None;
        if !self.try_reap() {
            kill_group(self.pid);
            let _ = self.child.wait();
        }
        // Anything the group left behind dies with it.
        kill_group(self.pid);
        live().retain(|p| *p != self.pid);
    }
}

impl Drop for ChildProcess {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Waits until `fd` is ready for `events` or `deadline` passes.
fn wait_for<Fd: std::os::fd::AsFd>(
    fd: &Fd,
    events: PollFlags,
    deadline: Option<Instant>,
) -> Result<(), ChildError> {
    loop {
        let timeout = match deadline {
            Some(d) => {
                let left = d.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    return Err(ChildError::Timeout);
                }
                Some(Timespec::try_from(left).unwrap_or(Timespec {
                    tv_sec: i64::from(i32::MAX),
                    tv_nsec: 0,
                }))
            }
            None => None,
        };
        let mut fds = [PollFd::new(fd, events)];
        match poll(&mut fds, timeout.as_ref()) {
            Ok(0) => {} // timed out: the loop checks the deadline
            Ok(_) => return Ok(()),
            Err(rustix::io::Errno::INTR) => {}
            Err(e) => return Err(ChildError::Io(e.to_string())),
        }
    }
}

/// Solves between two refreshes of a child's list of threads.
pub const CPU_REFRESH: u32 = 32;

/// The CPU time of a child, lap by lap (see the module docs).
pub struct CpuClock {
    pid: u32,
    tasks: Vec<File>,
    mark: Option<u64>,
    laps: u32,
}

impl CpuClock {
    fn new(pid: u32) -> CpuClock {
        let mut c = CpuClock {
            pid,
            tasks: Vec::new(),
            mark: None,
            laps: 0,
        };
        c.reset();
        c
    }

    /// Lists the child's threads again and starts a lap now.
    pub fn reset(&mut self) {
        self.tasks.clear();
        if let Ok(dir) = std::fs::read_dir(format!("/proc/{}/task", self.pid)) {
            for e in dir.flatten() {
                if let Ok(f) = File::open(e.path().join("schedstat")) {
                    self.tasks.push(f);
                }
            }
        }
        self.mark = self.read().0;
    }

    /// The summed CPU time of the known threads (ns), and whether every
    /// thread could be read (a thread that ended cannot).
    fn read(&self) -> (Option<u64>, bool) {
        use std::os::unix::fs::FileExt;
        if self.tasks.is_empty() {
            return (None, false);
        }
        let mut buf = [0u8; 96];
        let (mut total, mut all) = (0u64, true);
        for f in &self.tasks {
            let ns = f.read_at(&mut buf, 0).ok().and_then(|n| {
                let text = std::str::from_utf8(&buf[..n]).ok()?;
                text.split_whitespace().next()?.parse::<u64>().ok()
            });
            match ns {
                Some(ns) => total = total.saturating_add(ns),
                None => all = false,
            }
        }
        (Some(total), all)
    }

    /// The CPU time since the last lap (or reset), and a new lap from now.
    pub fn lap(&mut self) -> Option<Duration> {
        let (now, all) = self.read();
        let lap = match (now, self.mark) {
            (Some(n), Some(m)) => Some(Duration::from_nanos(n.saturating_sub(m))),
            _ => None,
        };
        self.laps += 1;
        if !all || self.laps.is_multiple_of(CPU_REFRESH) {
            self.reset();
        } else {
            self.mark = now;
        }
        lap
    }
}

/// Whether process `pid` is gone: no `/proc` entry (reaped), for tests.
pub fn is_gone(pid: u32) -> bool {
    !Path::new(&format!("/proc/{pid}")).exists()
}
