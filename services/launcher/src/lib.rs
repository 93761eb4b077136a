//! The launcher: starts a process set described by a profile in `deploy/profiles/`, waits for
//! each process to be ready, supervises them (restart on crash with back-off, per policy),
//! and stops them in reverse order.
//!
//! A profile is a TOML file:
//!
//! ```toml
//! name = "sim"
//! description = "the process set against the simulator"
//! config = "deploy/config/sim.toml"   # passed to the processes as {config}
//!
//! [[process]]
//! name = "agv-sim"                    # unique in the profile
//! command = "agv-sim"                 # next to the agv executable, else on PATH
//! args = ["--world", "{world}", "--config", "{config}"]
//! ready_log = "agv-sim started"       # ready when a log line contains this...
//! ready_after_s = 0.0                 # ...or after this long (when ready_log is empty)
//! ready_timeout_s = 20.0
//! restart = "on-failure"              # never | on-failure | always
//! restart_backoff_s = 0.5             # doubles per restart, up to 10 s
//! max_restarts = 10                   # in a row; then the process is given up (state failed)
//! stable_after_s = 10.0               # a run this long resets the back-off and the count
//! cpu = [1]                           # optional CPU affinity (taskset)
//! realtime_priority = 0               # optional SCHED_FIFO priority (chrt), 0 = normal
//! publishes = ["agv/v1/wheel_odometry"]  # topics whose sample age `agv status` shows
//! ```
//!
//! `{name}` in `command` and `args` is replaced from the variables the caller gives (`config`
//! always; `agv demo` adds `world`, `out`, ...). Every process's stdout and stderr lines are
//! forwarded to the launcher's sink prefixed with `[name]`.

#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

mod error;
pub mod goal;
pub mod map_save;
pub mod supervise;

pub use error::{GoalProblem, LaunchError, MapSaveProblem};

use std::collections::BTreeMap;
use std::fmt;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

/// Restart policy of a process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Restart {
    /// Never restart.
    Never,
    /// Restart when it exits with a failure or a signal.
    OnFailure,
    /// Restart whenever it exits.
    Always,
}

fn default_timeout() -> f64 {
    20.0
}
fn default_backoff() -> f64 {
    0.5
}
fn default_max_restarts() -> u32 {
    10
}
fn default_stable_after() -> f64 {
    10.0
}
fn default_restart() -> Restart {
    Restart::OnFailure
}

/// One process of a profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessSpec {
    /// Unique name.
    pub name: String,
    /// The executable.
    pub command: String,
    /// Its arguments.
    #[serde(default)]
    pub args: Vec<String>,
    /// Ready once a line of its output contains this.
    #[serde(default)]
    pub ready_log: String,
    /// Without `ready_log`: ready this long after start, s.
    #[serde(default)]
    pub ready_after_s: f64,
    /// Start-up fails if not ready within this, s.
    #[serde(default = "default_timeout")]
    pub ready_timeout_s: f64,
    /// Restart policy.
    #[serde(default = "default_restart")]
    pub restart: Restart,
    /// First restart delay, s (doubles, up to 10 s).
    #[serde(default = "default_backoff")]
    pub restart_backoff_s: f64,
    /// Restarts in a row (each run shorter than `stable_after_s`) before the process is
    /// given up.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    /// A run at least this long counts as recovered, s: the next failure restarts after the
    /// first back-off again and starts a new count against `max_restarts`. A vehicle that
    /// loses a process once an hour keeps it for months; one that crashes at start-up is
    /// given up after `max_restarts` tries.
    #[serde(default = "default_stable_after")]
    pub stable_after_s: f64,
    /// CPU affinity.
    #[serde(default)]
    pub cpu: Vec<usize>,
    /// SCHED_FIFO priority, 0 = normal scheduling.
    #[serde(default)]
    pub realtime_priority: u8,
    /// Topics it publishes (for the sample ages of `agv status`).
    #[serde(default)]
    pub publishes: Vec<String>,
    /// Extra environment variables.
    #[serde(default)]
    pub env: BTreeMap<String, String>,
}

/// A process set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    /// Profile name.
    pub name: String,
    /// One line about it.
    #[serde(default)]
    pub description: String,
    /// Vehicle configuration passed as `{config}`.
    pub config: String,
    /// The processes, in start order.
    pub process: Vec<ProcessSpec>,
}

impl Profile {
    /// Reads and checks a profile file.
    pub fn load(path: &Path) -> Result<Self, LaunchError> {
        let text = std::fs::read_to_string(path).map_err(|source| LaunchError::ReadProfile {
            path: path.to_path_buf(),
            source,
        })?;
        let p: Profile = toml::from_str(&text).map_err(|e| {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            let msg = e.message().split_whitespace().collect::<Vec<_>>().join(" ");
            LaunchError::Profile {
                path: path.to_path_buf(),
                line,
                message: msg,
            }
        })?;
        let mut seen = std::collections::HashSet::new();
        for (i, proc) in p.process.iter().enumerate() {
            if proc.name.is_empty() || !seen.insert(proc.name.clone()) {
                return Err(LaunchError::Profile {
                    path: path.to_path_buf(),
                    line: None,
                    message: format!("process[{i}].name: empty or duplicate ({:?})", proc.name),
                });
            }
            if !(proc.ready_timeout_s.is_finite() && proc.ready_timeout_s > 0.0) {
                return Err(LaunchError::Profile {
                    path: path.to_path_buf(),
                    line: None,
                    message: format!("process[{i}].ready_timeout_s: must be > 0"),
                });
            }
        }
        if p.process.is_empty() {
            return Err(LaunchError::Profile {
                path: path.to_path_buf(),
                line: None,
                message: "no [[process]]".into(),
            });
        }
        Ok(p)
    }

    /// The profile `name` from the profile directory (`deploy/profiles/NAME.toml`).
    pub fn find(dir: &Path, name: &str) -> Result<Self, LaunchError> {
        Self::load(&dir.join(format!("{name}.toml")))
    }

    /// Adds the VDA 5050 fleet adapter ([`FLEET_ADAPTER`]) as the last process when the
    /// vehicle configuration `config_text` has a `[fleet]` table and the profile does not list
    /// it itself. `broker` (`host:port`, from `agv run --broker` or `--set broker=...`)
    /// overrides `fleet.broker` through [`FLEET_BROKER_ENV`]. Returns whether it was added; a
    /// configuration that is not TOML adds nothing (the configuration check reports it).
    pub fn add_fleet_adapter(&mut self, config_text: &str, broker: Option<&str>) -> bool {
        let has_fleet = toml::from_str::<toml::Table>(config_text)
            .is_ok_and(|t| t.get("fleet").is_some_and(toml::Value::is_table));
        if !has_fleet || self.process.iter().any(|p| p.name == FLEET_ADAPTER) {
            return false;
        }
        let mut env = BTreeMap::new();
        if let Some(b) = broker {
            env.insert(FLEET_BROKER_ENV.to_string(), b.to_string());
        }
        self.process.push(ProcessSpec {
            name: FLEET_ADAPTER.into(),
            command: FLEET_ADAPTER.into(),
            args: vec!["--config".into(), "{config}".into()],
            ready_log: "fleet adapter started".into(),
            ready_after_s: 0.0,
            ready_timeout_s: default_timeout(),
            restart: Restart::OnFailure,
            restart_backoff_s: default_backoff(),
            max_restarts: default_max_restarts(),
            stable_after_s: default_stable_after(),
            cpu: Vec::new(),
            realtime_priority: 0,
            publishes: vec![agv_ipc_types::service::GOAL.into()],
            env,
        });
        true
    }
}

/// Name (and executable) of the VDA 5050 fleet adapter's process.
pub const FLEET_ADAPTER: &str = "fleet-adapter";

/// The environment variable that overrides the fleet adapter's broker (`host:port`).
pub const FLEET_BROKER_ENV: &str = "AGV_FLEET_BROKER";

fn expand(s: &str, vars: &BTreeMap<String, String>) -> String {
    let mut out = s.to_string();
    for (k, v) in vars {
        out = out.replace(&format!("{{{k}}}"), v);
    }
    out
}

/// Where the process set's binaries are: next to the running executable (a cargo target
/// directory or the vehicle's install directory), else on `PATH`.
pub fn resolve_binary(command: &str) -> PathBuf {
    if command.contains('/') {
        return PathBuf::from(command);
    }
    if let Ok(exe) = std::env::current_exe()
        && let Some(dir) = exe.parent()
    {
        let candidate = dir.join(command);
        if candidate.exists() {
            return candidate;
        }
    }
    PathBuf::from(command)
}

/// State of a supervised process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum State {
    /// Started, not ready yet.
    Starting,
    /// Ready (or restarted after being ready).
    Running,
    /// Exited; a restart is pending.
    Restarting,
    /// Exited and not restarted (policy or too many restarts).
    Failed,
    /// Exited cleanly and not restarted.
    Exited,
    /// Stopped by the launcher.
    Stopped,
}

/// One process's status, for `agv status`.
#[derive(Debug, Clone, Serialize)]
pub struct ProcessStatus {
    /// Name.
    pub name: String,
    /// State.
    pub state: State,
    /// PID while running.
    pub pid: Option<u32>,
    /// Restarts so far.
    pub restarts: u32,
    /// Restarts in a row without a stable run (counted against `max_restarts`).
    pub restarts_in_row: u32,
    /// How the last run ended.
    pub last_exit: Option<String>,
    /// Topics it publishes.
    pub publishes: Vec<String>,
}

/// A line of output of a process.
#[derive(Debug, Clone)]
pub struct LogLine {
    /// The process.
    pub process: String,
    /// The line.
    pub line: String,
}

struct Running {
    spec: ProcessSpec,
    child: Option<Child>,
    state: State,
    restarts: u32,
    restarts_in_row: u32,
    last_exit: Option<String>,
    restart_at: Option<Instant>,
    backoff_s: f64,
    started: Instant,
    ready: bool,
}

/// A started process set.
pub struct Launcher {
    procs: Vec<Running>,
    vars: BTreeMap<String, String>,
    env: BTreeMap<String, String>,
    lines_tx: mpsc::Sender<LogLine>,
    lines_rx: mpsc::Receiver<LogLine>,
    sink: Box<dyn FnMut(&LogLine)>,
}

impl fmt::Debug for Launcher {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Launcher")
            .field("processes", &self.status())
            .finish()
    }
}

impl Launcher {
    /// Starts `profile`'s processes in order, each once the previous one is ready.
    /// `vars` fill `{name}` in commands and arguments (`config` is added from the profile);
    /// `env` is added to every process's environment (for example `AGV_IPC_DOMAIN`);
    /// `sink` receives every output line.
    pub fn start(
        profile: &Profile,
        vars: BTreeMap<String, String>,
        env: BTreeMap<String, String>,
        sink: Box<dyn FnMut(&LogLine)>,
        shutdown: &dyn Fn() -> bool,
    ) -> Result<Self, LaunchError> {
        let mut vars = vars;
        vars.entry("config".to_string())
            .or_insert_with(|| profile.config.clone());
        let (lines_tx, lines_rx) = mpsc::channel();
        let mut l = Launcher {
            procs: Vec::new(),
            vars,
            env,
            lines_tx,
            lines_rx,
            sink,
        };
        for spec in &profile.process {
            let mut r = Running {
                spec: spec.clone(),
                child: None,
                state: State::Starting,
                restarts: 0,
                restarts_in_row: 0,
                last_exit: None,
                restart_at: None,
                backoff_s: spec.restart_backoff_s.max(0.0),
                started: Instant::now(),
                ready: false,
            };
            if let Err(e) = l.spawn(&mut r) {
                l.procs.push(r);
                l.stop();
                return Err(e);
            }
            l.procs.push(r);
            let i = l.procs.len() - 1;
            if let Err(e) = l.wait_ready(i, shutdown) {
                l.stop();
                return Err(e);
            }
        }
        Ok(l)
    }

    fn spawn(&self, r: &mut Running) -> Result<(), LaunchError> {
        let spec = &r.spec;
        let program = resolve_binary(&expand(&spec.command, &self.vars));
        let args: Vec<String> = spec.args.iter().map(|a| expand(a, &self.vars)).collect();
        let mut cmd = if spec.realtime_priority > 0 || !spec.cpu.is_empty() {
            // Affinity and real-time priority through util-linux, so no unsafe pre_exec.
            let mut wrapper: Vec<String> = Vec::new();
            if !spec.cpu.is_empty() {
                let cpus: Vec<String> = spec.cpu.iter().map(usize::to_string).collect();
                wrapper.extend(["taskset".into(), "-c".into(), cpus.join(",")]);
            }
            if spec.realtime_priority > 0 {
                wrapper.extend([
                    "chrt".into(),
                    "-f".into(),
                    spec.realtime_priority.to_string(),
                ]);
            }
            let mut c = Command::new(&wrapper[0]);
            c.args(&wrapper[1..]).arg(&program).args(&args);
            c
        } else {
            let mut c = Command::new(&program);
            c.args(&args);
            c
        };
        cmd.envs(&self.env)
            .envs(&spec.env)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        let mut child = cmd.spawn().map_err(|source| LaunchError::Spawn {
            process: spec.name.clone(),
            program: program.clone(),
            source,
        })?;
        for pipe in [
            child
                .stdout
                .take()
                .map(|p| Box::new(p) as Box<dyn std::io::Read + Send>),
            child
                .stderr
                .take()
                .map(|p| Box::new(p) as Box<dyn std::io::Read + Send>),
        ]
        .into_iter()
        .flatten()
        {
            let tx = self.lines_tx.clone();
            let name = spec.name.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(pipe).lines().map_while(Result::ok) {
                    if tx
                        .send(LogLine {
                            process: name.clone(),
                            line,
                        })
                        .is_err()
                    {
                        break;
                    }
                }
            });
        }
        r.child = Some(child);
        r.started = Instant::now();
        Ok(())
    }

    fn wait_ready(&mut self, i: usize, shutdown: &dyn Fn() -> bool) -> Result<(), LaunchError> {
        let timeout = Duration::from_secs_f64(self.procs[i].spec.ready_timeout_s);
        loop {
            self.pump_lines();
            let r = &mut self.procs[i];
            if r.ready {
                r.state = State::Running;
                return Ok(());
            }
            if r.spec.ready_log.is_empty()
                && r.started.elapsed().as_secs_f64() >= r.spec.ready_after_s
            {
                r.ready = true;
                continue;
            }
            if let Some(child) = r.child.as_mut()
                && let Ok(Some(status)) = child.try_wait()
            {
                self.pump_lines();
                return Err(LaunchError::ExitedBeforeReady {
                    process: self.procs[i].spec.name.clone(),
                    status: describe(status),
                });
            }
            if r.started.elapsed() > timeout {
                return Err(LaunchError::NotReady {
                    process: r.spec.name.clone(),
                    timeout_s: timeout.as_secs_f64(),
                    ready_log: r.spec.ready_log.clone(),
                });
            }
            if shutdown() {
                return Err(LaunchError::StopDuringStartUp);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn pump_lines(&mut self) {
        while let Ok(l) = self.lines_rx.try_recv() {
            if let Some(r) = self.procs.iter_mut().find(|r| r.spec.name == l.process)
                && !r.ready
                && !r.spec.ready_log.is_empty()
                && l.line.contains(&r.spec.ready_log)
            {
                r.ready = true;
            }
            (self.sink)(&l);
        }
    }

    /// Supervises: forwards output, notices exits, restarts per policy. Call often (every
    /// 10-100 ms).
    pub fn poll(&mut self) {
        self.pump_lines();
        for i in 0..self.procs.len() {
            let now = Instant::now();
            let r = &mut self.procs[i];
            if let Some(child) = r.child.as_mut()
                && let Ok(Some(status)) = child.try_wait()
            {
                r.child = None;
                r.last_exit = Some(describe(status));
                let wants = match r.spec.restart {
                    Restart::Never => false,
                    Restart::OnFailure => !status.success(),
                    Restart::Always => true,
                };
                let ran_s = now.duration_since(r.started).as_secs_f64();
                if ran_s >= r.spec.stable_after_s {
                    r.restarts_in_row = 0;
                    r.backoff_s = r.spec.restart_backoff_s.max(0.0);
                }
                if wants && r.restarts_in_row < r.spec.max_restarts {
                    r.state = State::Restarting;
                    r.restart_at = Some(now + Duration::from_secs_f64(r.backoff_s));
                    r.backoff_s = (r.backoff_s * 2.0).clamp(0.1, 10.0);
                } else {
                    r.state = if status.success() {
                        State::Exited
                    } else {
                        State::Failed
                    };
                }
                let line = LogLine {
                    process: r.spec.name.clone(),
                    line: format!(
                        "(launcher) exited after {ran_s:.1} s: {}; {}",
                        r.last_exit.as_deref().unwrap_or(""),
                        match r.state {
                            State::Restarting => format!(
                                "restarting in {:.1} s (restart {} in a row of at most {})",
                                r.backoff_s / 2.0,
                                r.restarts_in_row + 1,
                                r.spec.max_restarts
                            ),
                            State::Failed if wants =>
                                format!("given up after {} restarts in a row", r.restarts_in_row),
                            _ => "not restarted".into(),
                        }
                    ),
                };
                (self.sink)(&line);
                if !status.success() {
                    self.remove_dead_nodes(&self.procs[i].spec.name.clone());
                }
            }
            let r = &mut self.procs[i];
            if r.state == State::Restarting && r.restart_at.is_some_and(|t| now >= t) {
                r.restart_at = None;
                r.restarts += 1;
                r.restarts_in_row += 1;
                let mut tmp = Running {
                    spec: r.spec.clone(),
                    child: None,
                    state: State::Running,
                    restarts: r.restarts,
                    restarts_in_row: r.restarts_in_row,
                    last_exit: r.last_exit.clone(),
                    restart_at: None,
                    backoff_s: r.backoff_s,
                    started: now,
                    ready: true,
                };
                match self.spawn(&mut tmp) {
                    Ok(()) => self.procs[i] = tmp,
                    Err(e) => {
                        let r = &mut self.procs[i];
                        r.state = State::Failed;
                        r.last_exit = Some(e.to_string());
                    }
                }
            }
        }
    }

    /// Every process's status.
    pub fn status(&self) -> Vec<ProcessStatus> {
        self.procs
            .iter()
            .map(|r| ProcessStatus {
                name: r.spec.name.clone(),
                state: r.state,
                pid: r.child.as_ref().map(Child::id),
                restarts: r.restarts,
                restarts_in_row: r.restarts_in_row,
                last_exit: r.last_exit.clone(),
                publishes: r.spec.publishes.clone(),
            })
            .collect()
    }

    /// After `name` died: removes what dead processes left in the set's shared memory
    /// (iceoryx2 keeps a dead node's files until someone removes them, so a process that
    /// crashes again and again would fill /dev/shm), and says what it did.
    fn remove_dead_nodes(&mut self, name: &str) {
        let domain = self.env.get(agv_ipc::DOMAIN_ENV).cloned();
        let line = match agv_ipc::cleanup_domain(domain.as_deref()) {
            Ok(c) if c.removed == 0 && c.failed == 0 => return,
            Ok(c) if c.failed == 0 => format!(
                "(launcher) removed the shared memory of {} dead node(s) of domain {}",
                c.removed,
                domain.as_deref().unwrap_or("default")
            ),
            Ok(c) => format!(
                "(launcher) removed the shared memory of {} dead node(s) of domain {}; {} \
                 could not be removed",
                c.removed,
                domain.as_deref().unwrap_or("default"),
                c.failed
            ),
            Err(e) => format!("(launcher) shared-memory clean-up after its exit failed: {e}"),
        };
        (self.sink)(&LogLine {
            process: name.to_string(),
            line,
        });
    }

    /// The PID of a running process.
    pub fn pid(&self, name: &str) -> Option<u32> {
        self.procs
            .iter()
            .find(|r| r.spec.name == name)
            .and_then(|r| r.child.as_ref().map(Child::id))
    }

    /// True while every process runs (none failed or exited).
    pub fn healthy(&self) -> bool {
        self.procs.iter().all(|r| {
            matches!(
                r.state,
                State::Running | State::Restarting | State::Starting
            )
        })
    }

    /// Stops every process in reverse start order: SIGTERM, then SIGKILL after 5 s.
    pub fn stop(&mut self) {
        for i in (0..self.procs.len()).rev() {
            if let Some(mut child) = self.procs[i].child.take() {
                let pid = child.id().to_string();
                let _ = Command::new("kill").args(["-TERM", &pid]).status();
                let deadline = Instant::now() + Duration::from_secs(5);
                let status = loop {
                    match child.try_wait() {
                        Ok(Some(s)) => break Some(s),
                        Ok(None) if Instant::now() < deadline => {
                            self.pump_lines();
                            std::thread::sleep(Duration::from_millis(10));
                        }
                        _ => {
                            let _ = child.kill();
                            break child.wait().ok();
                        }
                    }
                };
                let r = &mut self.procs[i];
                r.state = State::Stopped;
                r.last_exit = status.map(describe);
            }
        }
        // Let the reader threads deliver the last lines.
        std::thread::sleep(Duration::from_millis(50));
        self.pump_lines();
    }
}

impl Drop for Launcher {
    fn drop(&mut self) {
        if self.procs.iter().any(|r| r.child.is_some()) {
            self.stop();
        }
    }
}

fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(0), _) => "exit 0".into(),
        (Some(c), _) => format!("exit {c}"),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => "unknown".into(),
    }
}

#[cfg(test)]
mod test {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        std::fs::create_dir_all(dir).unwrap();
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    fn tmp(tag: &str) -> PathBuf {
        std::env::temp_dir().join(format!("agv-launcher-{tag}-{}", std::process::id()))
    }

    /// A process that crashes after running longer than `stable_after_s` is restarted every
    /// time (its count in a row starts again), one that crashes sooner is given up after
    /// `max_restarts`.
    #[test]
    fn a_stable_run_resets_the_restart_budget() {
        let d = tmp("stable");
        let profile = |stable: f64| {
            let p = write(
                &d,
                &format!("p{stable}.toml"),
                &format!(
                    r#"name = "t"
config = "cfg.toml"
[[process]]
name = "crasher"
command = "sh"
args = ["-c", "echo crasher up; sleep 0.3; exit 3"]
ready_log = "crasher up"
restart = "on-failure"
restart_backoff_s = 0.05
max_restarts = 2
stable_after_s = {stable}
"#
                ),
            );
            Profile::load(&p).unwrap()
        };
        // Runs of ~0.3 s against a 0.1 s stability: 5 restarts, never given up.
        let mut l = Launcher::start(
            &profile(0.1),
            BTreeMap::new(),
            BTreeMap::new(),
            Box::new(|_: &LogLine| {}),
            &|| false,
        )
        .unwrap();
        let deadline = Instant::now() + Duration::from_secs(60);
        while l.status()[0].restarts < 5 {
            assert!(Instant::now() < deadline, "{:?}", l.status());
            assert_ne!(l.status()[0].state, State::Failed, "{:?}", l.status());
            l.poll();
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(l.status()[0].restarts_in_row <= 1, "{:?}", l.status());
        l.stop();
        // The same runs against a 100 s stability: given up after 2 in a row.
        let mut l = Launcher::start(
            &profile(100.0),
            BTreeMap::new(),
            BTreeMap::new(),
            Box::new(|_: &LogLine| {}),
            &|| false,
        )
        .unwrap();
        let deadline = Instant::now() + Duration::from_secs(60);
        while l.status()[0].state != State::Failed {
            assert!(Instant::now() < deadline, "{:?}", l.status());
            l.poll();
            std::thread::sleep(Duration::from_millis(10));
        }
        assert_eq!(l.status()[0].restarts, 2);
        l.stop();
    }

    #[test]
    fn profiles_are_checked() {
        let d = tmp("check");
        let p = write(
            &d,
            "bad.toml",
            "name = \"x\"\nconfig = \"c\"\n[[process]]\nname = \"a\"\ncommand = \"true\"\nrestart = \"sometimes\"\n",
        );
        let e = Profile::load(&p).unwrap_err();
        assert!(e.to_string().contains("bad.toml:6"), "{e}");
        let p = write(
            &d,
            "dup.toml",
            "name = \"x\"\nconfig = \"c\"\n[[process]]\nname = \"a\"\ncommand = \"true\"\n[[process]]\nname = \"a\"\ncommand = \"true\"\n",
        );
        assert!(
            Profile::load(&p)
                .unwrap_err()
                .to_string()
                .contains("duplicate")
        );
    }

    #[test]
    fn the_fleet_adapter_is_added_only_for_a_configuration_with_a_fleet_table() {
        let base = Profile {
            name: "p".into(),
            description: String::new(),
            config: "c.toml".into(),
            process: vec![ProcessSpec {
                name: "a".into(),
                command: "true".into(),
                args: vec![],
                ready_log: String::new(),
                ready_after_s: 0.0,
                ready_timeout_s: 1.0,
                restart: Restart::Never,
                restart_backoff_s: 0.5,
                max_restarts: 0,
                stable_after_s: 10.0,
                cpu: vec![],
                realtime_priority: 0,
                publishes: vec![],
                env: BTreeMap::new(),
            }],
        };
        let mut p = base.clone();
        assert!(!p.add_fleet_adapter("schema_version = 1\n[vehicle]\n", Some("h:1")));
        assert!(!p.add_fleet_adapter("not toml [", None));
        assert_eq!(p, base);
        let with = "schema_version = 1\n[fleet]\nserial_number = \"sim-1\"\n";
        assert!(p.add_fleet_adapter(with, Some("127.0.0.1:18830")));
        let f = p.process.last().unwrap();
        assert_eq!(f.name, FLEET_ADAPTER);
        assert_eq!(f.args, ["--config", "{config}"]);
        assert_eq!(
            f.env.get(FLEET_BROKER_ENV).map(String::as_str),
            Some("127.0.0.1:18830")
        );
        // Not twice.
        assert!(!p.add_fleet_adapter(with, None));
        assert_eq!(p.process.len(), 2);
    }

    #[test]
    fn starts_in_order_waits_for_readiness_restarts_and_stops() {
        let d = tmp("run");
        let p = write(
            &d,
            "p.toml",
            r#"name = "t"
config = "cfg.toml"
[[process]]
name = "first"
command = "sh"
args = ["-c", "echo first is up with {config}; exec sleep 30"]
ready_log = "first is up"
[[process]]
name = "crasher"
command = "sh"
args = ["-c", "echo crasher up; sleep 0.2; exit 3"]
ready_log = "crasher up"
restart = "on-failure"
restart_backoff_s = 0.1
max_restarts = 2
"#,
        );
        let profile = Profile::load(&p).unwrap();
        let lines = std::rc::Rc::new(std::cell::RefCell::new(Vec::<String>::new()));
        let sink_lines = lines.clone();
        let mut l = Launcher::start(
            &profile,
            BTreeMap::new(),
            BTreeMap::new(),
            Box::new(move |l: &LogLine| {
                sink_lines
                    .borrow_mut()
                    .push(format!("[{}] {}", l.process, l.line))
            }),
            &|| false,
        )
        .unwrap();
        assert!(
            lines
                .borrow()
                .iter()
                .any(|l| l == "[first] first is up with cfg.toml"),
            "{:?}",
            lines.borrow()
        );
        let deadline = Instant::now() + Duration::from_secs(30);
        while l.status()[1].state != State::Failed {
            assert!(Instant::now() < deadline, "{:?}", l.status());
            l.poll();
            std::thread::sleep(Duration::from_millis(20));
        }
        let s = l.status();
        assert_eq!(s[1].restarts, 2);
        assert_eq!(s[1].last_exit.as_deref(), Some("exit 3"));
        assert_eq!(s[0].state, State::Running);
        l.stop();
        let s = l.status();
        assert_eq!(s[0].state, State::Stopped);
        assert!(
            lines.borrow().iter().any(|l| l.contains("given up")),
            "{:?}",
            lines.borrow()
        );
    }

    #[test]
    fn a_process_that_never_gets_ready_fails_the_start_and_stops_the_others() {
        let d = tmp("notready");
        let p = write(
            &d,
            "p.toml",
            "name = \"t\"\nconfig = \"c\"\n[[process]]\nname = \"a\"\ncommand = \"sleep\"\nargs = [\"30\"]\nready_after_s = 0.0\n[[process]]\nname = \"b\"\ncommand = \"sleep\"\nargs = [\"30\"]\nready_log = \"never\"\nready_timeout_s = 0.3\n",
        );
        let profile = Profile::load(&p).unwrap();
        let e = Launcher::start(
            &profile,
            BTreeMap::new(),
            BTreeMap::new(),
            Box::new(|_| {}),
            &|| false,
        )
        .unwrap_err();
        assert!(e.to_string().contains("b was not ready"), "{e}");
        let e = Launcher::start(
            &Profile {
                process: vec![ProcessSpec {
                    command: "/nonexistent/binary".into(),
                    ..profile.process[0].clone()
                }],
                ..profile
            },
            BTreeMap::new(),
            BTreeMap::new(),
            Box::new(|_| {}),
            &|| false,
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("cannot start /nonexistent/binary"),
            "{e}"
        );
        assert!(
            matches!(&e, LaunchError::Spawn { process, .. } if process == "a"),
            "{e:?}"
        );
        let source = std::error::Error::source(&e).expect("the OS error is kept");
        assert!(source.downcast_ref::<std::io::Error>().is_some());
    }
}
