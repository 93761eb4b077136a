//! `agv run` and `agv status`: the launcher's loop, its status file and the sample ages.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use agv_ipc::clock::monotonic_ns;
use agv_ipc::{Bus, Publisher, Subscriber, Topic, shutdown_requested};
use agv_ipc_types::*;
use serde::{Deserialize, Serialize};

use crate::{LaunchError, Launcher, LogLine, ProcessStatus, Profile};

/// Where a process set's status file lives: `$AGV_RUNTIME_DIR`, else
/// `/tmp/agv-run-<domain>` (`default` for the default domain).
pub fn runtime_dir(domain: Option<&str>) -> PathBuf {
    match std::env::var_os("AGV_RUNTIME_DIR") {
        Some(d) => PathBuf::from(d),
        None => std::env::temp_dir().join(format!("agv-run-{}", domain.unwrap_or("default"))),
    }
}

/// The status file's content.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StatusFile {
    /// Profile name.
    pub profile: String,
    /// IPC domain (`None`: default).
    pub domain: Option<String>,
    /// PID of the launcher.
    pub launcher_pid: u32,
    /// `CLOCK_MONOTONIC` ns when written.
    pub written_ns: u64,
    /// The processes.
    pub processes: Vec<ProcessEntry>,
    /// Age of the last sample per topic, s (absent: none seen).
    pub topics: BTreeMap<String, f64>,
    /// The navigation goal in force (the last one published) and how it goes.
    #[serde(default)]
    pub goal: Option<GoalEntry>,
}

/// The goal in force, in the status file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoalEntry {
    /// Its id.
    pub goal_id: u32,
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// Heading, rad.
    pub theta: f64,
    /// A stop (`agv cancel`, a fleet adapter's cancelOrder or startPause), not a place.
    pub stop: bool,
    /// The planner's last answer for it (`Valid`, `NoPath`, ...), if any.
    pub path: Option<String>,
    /// The controller's state on a plan of it (`Tracking`, `GoalReached`, ...), if any.
    pub controller: Option<String>,
}

/// Follows the goal in force from the bus, for the status file, and keeps it: every new goal
/// (or cancel) it sees is published again from the launcher's own publisher, whose history
/// outlives the sender. A planner restarted after `agv goal` (without `--wait`) has exited
/// takes the goal in force from that history (the planner keeps the newest of what it finds
/// there, by `stamp_ns`: a republished copy is newer than its original, and older than any
/// later goal of another sender). The copy has the original's `goal_id`: the planner plans
/// for a `goal_id` once, so the copy changes nothing while the planner lives.
struct GoalTracker {
    goals: Subscriber<Goal>,
    keeper: Publisher<Goal>,
    paths: Subscriber<agv_ipc_types::Path>,
    commands: Subscriber<WheelCommand>,
    entry: Option<GoalEntry>,
    first_plan: Option<u32>,
}

impl GoalTracker {
    fn new(bus: &Bus) -> Result<Self, LaunchError> {
        let e = LaunchError::Ipc;
        Ok(Self {
            goals: bus.polling_subscriber().map_err(e)?,
            keeper: bus.publisher().map_err(e)?,
            paths: bus.polling_subscriber().map_err(e)?,
            commands: bus.polling_subscriber().map_err(e)?,
            entry: None,
            first_plan: None,
        })
    }

    /// Takes what the bus has (call it often: a goal of a short-lived publisher such as
    /// `agv cancel` is readable only while that process lives).
    fn poll(&mut self) {
        // A planner that (re)started since gets the kept goal from the history now.
        let _ = self.keeper.update_connections();
        if let Ok(Some(g)) = self.goals.latest()
            && self.entry.as_ref().is_none_or(|e| e.goal_id != g.goal_id)
        {
            self.first_plan = None;
            // The copy keeps the goal for a planner that restarts after its sender is gone
            // (a failed publish only loses that; the status file still follows it).
            if let Err(e) = self.keeper.publish(&g) {
                eprintln!(
                    "agv run: goal {} not kept for a restarted planner: {e}",
                    g.goal_id
                );
            }
            self.entry = Some(GoalEntry {
                goal_id: g.goal_id,
                x: g.x,
                y: g.y,
                theta: g.theta,
                stop: g.command() == Some(GoalCommand::Cancel),
                path: None,
                controller: None,
            });
        }
        let Some(entry) = self.entry.as_mut() else {
            return;
        };
        while let Ok(Some(p)) = self.paths.try_recv() {
            // A cancel's answer carries the cancelled goal's id.
            if entry.stop && p.status() == Some(PathStatus::Empty) {
                entry.path = Some("Empty".into());
            } else if p.goal_id == entry.goal_id {
                self.first_plan.get_or_insert(p.plan_id);
                entry.path = Some(
                    p.status()
                        .map_or(format!("code {}", p.status), |s| format!("{s:?}")),
                );
            }
        }
        if let Ok(Some(c)) = self.commands.latest()
            && self.first_plan.is_some_and(|p| c.plan_id >= p)
        {
            entry.controller = c.tracking().map(|t| format!("{t:?}"));
        }
    }
}

/// One process in the status file.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ProcessEntry {
    /// Name.
    pub name: String,
    /// State (`starting`, `running`, `restarting`, `failed`, `exited`, `stopped`).
    pub state: String,
    /// PID while running.
    pub pid: Option<u32>,
    /// Restarts so far.
    pub restarts: u32,
    /// How the last run ended.
    pub last_exit: Option<String>,
    /// Age of its youngest sample among the topics it publishes, s.
    pub last_sample_age_s: Option<f64>,
}

/// Watches every topic of the contract and remembers when its last sample was made.
pub struct TopicAges {
    watchers: Vec<Box<dyn Watch>>,
    last: BTreeMap<&'static str, u64>,
}

trait Watch {
    fn name(&self) -> &'static str;
    fn newest_stamp(&self) -> Option<u64>;
}

struct Watcher<T: Topic>(Subscriber<T>);

impl<T: Topic> Watch for Watcher<T> {
    fn name(&self) -> &'static str {
        T::SERVICE
    }
    fn newest_stamp(&self) -> Option<u64> {
        self.0.latest().ok().flatten().map(|s| s.header().stamp_ns)
    }
}

impl TopicAges {
    /// Subscribes to every topic of the contract's list (ground truth included: `agv status`
    /// is not navigation), but the user-space CAN bus, whose instances are per bus name.
    pub fn new(bus: &Bus) -> Result<Self, LaunchError> {
        struct Subscribe<'a> {
            bus: &'a Bus,
            watchers: Vec<Box<dyn Watch>>,
            error: Option<LaunchError>,
        }
        impl agv_ipc_types::service::TopicVisitor for Subscribe<'_> {
            fn visit<T: Topic>(&mut self) {
                if self.error.is_some() || T::SERVICE == agv_ipc_types::service::CAN_BUS {
                    return;
                }
                match self.bus.polling_subscriber::<T>() {
                    Ok(s) => self.watchers.push(Box::new(Watcher(s))),
                    Err(e) => self.error = Some(LaunchError::Ipc(e)),
                }
            }
        }
        let mut visit = Subscribe {
            bus,
            watchers: Vec::new(),
            error: None,
        };
        agv_ipc_types::service::for_each_topic(&mut visit);
        if let Some(e) = visit.error {
            return Err(e);
        }
        let watchers = visit.watchers;
        Ok(Self {
            watchers,
            last: BTreeMap::new(),
        })
    }

    /// Takes every queued sample; returns the age of each topic's newest, s.
    pub fn update(&mut self) -> BTreeMap<String, f64> {
        let now = monotonic_ns();
        for w in &self.watchers {
            if let Some(s) = w.newest_stamp() {
                self.last.insert(w.name(), s);
            }
        }
        self.last
            .iter()
            .map(|(k, &v)| (k.to_string(), now.saturating_sub(v) as f64 / 1e9))
            .collect()
    }
}

fn entries(status: &[ProcessStatus], topics: &BTreeMap<String, f64>) -> Vec<ProcessEntry> {
    status
        .iter()
        .map(|p| ProcessEntry {
            name: p.name.clone(),
            state: serde_json::to_value(p.state)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default(),
            pid: p.pid,
            restarts: p.restarts,
            last_exit: p.last_exit.clone(),
            last_sample_age_s: p
                .publishes
                .iter()
                .filter_map(|t| topics.get(t).copied())
                .reduce(f64::min),
        })
        .collect()
}

/// Writes the status file atomically.
pub fn write_status(dir: &Path, status: &StatusFile) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let tmp = dir.join("status.json.tmp");
    std::fs::write(&tmp, serde_json::to_vec_pretty(status).unwrap_or_default())?;
    std::fs::rename(tmp, dir.join("status.json"))
}

/// Reads the status file of `domain`.
pub fn read_status(domain: Option<&str>) -> Result<StatusFile, LaunchError> {
    let path = runtime_dir(domain).join("status.json");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(source) => return Err(LaunchError::NotRunning { path, source }),
    };
    serde_json::from_str(&text).map_err(|source| LaunchError::Status { path, source })
}

/// `agv run`: starts the profile, supervises it until SIGINT/SIGTERM, stops it in reverse
/// order, removes its shared memory and status file. Output lines go to stderr prefixed
/// with the process name.
pub fn run(
    profile: &Profile,
    vars: BTreeMap<String, String>,
    domain: Option<&str>,
) -> Result<(), LaunchError> {
    let mut env = BTreeMap::new();
    if let Some(d) = domain {
        env.insert(agv_ipc::DOMAIN_ENV.to_string(), d.to_string());
    }
    // A configuration with [fleet] runs the VDA 5050 fleet adapter too; `broker` (from
    // `--set broker=HOST:PORT` or `agv run --broker`) overrides its fleet.broker.
    let mut profile = profile.clone();
    let profile = &mut profile;
    let config = vars.get("config").unwrap_or(&profile.config).clone();
    let broker = vars.get("broker").map(String::as_str);
    match std::fs::read_to_string(&config) {
        Ok(text) => {
            if profile.add_fleet_adapter(&text, broker) {
                eprintln!(
                    "agv run: {config} has [fleet]: fleet-adapter runs too{}",
                    broker.map_or(String::new(), |b| format!(" (broker {b})"))
                );
            } else if let Some(b) = broker {
                eprintln!(
                    "agv run: broker {b} given, but {config} has no [fleet]: no fleet adapter runs"
                );
            }
        }
        Err(e) => eprintln!("agv run: {config}: cannot read it for [fleet]: {e}"),
    }
    let profile = &*profile;
    // Our own node: watches the topics and installs the SIGINT/SIGTERM handling.
    let bus = Bus::open_in("agv-launcher", domain)?;
    let mut ages = TopicAges::new(&bus)?;
    let mut goal = GoalTracker::new(&bus)?;
    let sink = Box::new(|l: &LogLine| eprintln!("[{}] {}", l.process, l.line));
    let mut launcher = Launcher::start(profile, vars, env, sink, &shutdown_requested)?;
    eprintln!(
        "agv run: profile {} running ({} processes); Ctrl-C stops it",
        profile.name,
        launcher.status().len()
    );
    let dir = runtime_dir(domain);
    let mut last_write = Instant::now() - Duration::from_secs(10);
    while !shutdown_requested() {
        launcher.poll();
        goal.poll();
        if last_write.elapsed() >= Duration::from_secs(1) {
            last_write = Instant::now();
            let topics = ages.update();
            let file = StatusFile {
                profile: profile.name.clone(),
                domain: domain.map(str::to_string),
                launcher_pid: std::process::id(),
                written_ns: monotonic_ns(),
                processes: entries(&launcher.status(), &topics),
                topics,
                goal: goal.entry.clone(),
            };
            if let Err(e) = write_status(&dir, &file) {
                eprintln!("agv run: cannot write {}: {e}", dir.display());
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    eprintln!("agv run: stopping {}", profile.name);
    launcher.stop();
    drop(ages);
    drop(goal);
    drop(bus);
    let _ = std::fs::remove_file(dir.join("status.json"));
    let _ = std::fs::remove_dir(&dir);
    match agv_ipc::cleanup_domain(domain) {
        Ok(c) if c.alive > 0 => eprintln!(
            "agv run: {} processes of the domain are still alive",
            c.alive
        ),
        Ok(_) => {}
        Err(e) => eprintln!("agv run: shared-memory clean-up: {e}"),
    }
    Ok(())
}

/// The status as a table, for `agv status`.
pub fn format_status(s: &StatusFile) -> String {
    let now = monotonic_ns();
    let mut out = format!(
        "profile {} (domain {}), launcher pid {}, status {:.1} s old\n",
        s.profile,
        s.domain.as_deref().unwrap_or("default"),
        s.launcher_pid,
        now.saturating_sub(s.written_ns) as f64 / 1e9
    );
    out.push_str(&format!(
        "{:<16} {:<11} {:>8} {:>8} {:>12}  {}\n",
        "process", "state", "pid", "restarts", "last sample", "last exit"
    ));
    for p in &s.processes {
        out.push_str(&format!(
            "{:<16} {:<11} {:>8} {:>8} {:>12}  {}\n",
            p.name,
            p.state,
            p.pid.map_or("-".into(), |v| v.to_string()),
            p.restarts,
            p.last_sample_age_s
                .map_or("-".into(), |a| format!("{a:.2} s ago")),
            p.last_exit.as_deref().unwrap_or("-")
        ));
    }
    if let Some(g) = &s.goal {
        out.push_str(&format_goal(g));
    }
    out
}

/// The goal line of `agv status`.
pub fn format_goal(g: &GoalEntry) -> String {
    let what = if g.stop {
        "stop (the vehicle held where it is)".to_string()
    } else {
        format!("x {:.3} m, y {:.3} m, theta {:.3} rad", g.x, g.y, g.theta)
    };
    format!(
        "goal {}: {what}; planner {}, controller {}\n",
        g.goal_id,
        g.path.as_deref().unwrap_or("-"),
        g.controller.as_deref().unwrap_or("-")
    )
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn the_goal_line_says_what_is_in_force() {
        let mut g = GoalEntry {
            goal_id: 12,
            x: 7.65,
            y: -2.0,
            theta: 0.0,
            stop: false,
            path: Some("Valid".into()),
            controller: Some("Tracking".into()),
        };
        assert_eq!(
            format_goal(&g),
            "goal 12: x 7.650 m, y -2.000 m, theta 0.000 rad; planner Valid, controller Tracking\n"
        );
        g.stop = true;
        g.controller = None;
        assert!(format_goal(&g).contains("stop (the vehicle held where it is)"));
        assert!(format_goal(&g).ends_with("controller -\n"));
        // A status file of a launcher without the goal still reads.
        let old = r#"{"profile":"sim","domain":null,"launcher_pid":1,"written_ns":0,"processes":[],"topics":{}}"#;
        let s: StatusFile = serde_json::from_str(old).unwrap();
        assert!(s.goal.is_none());
    }
}
