//! The adapter's loop around [`Core`]: the MQTT client, its connection thread
//! ([`drive_connection`]), the shared-memory topics and the clock.
//!
//! Every 10 ms ([`Adapter::step`]) it takes the MQTT thread's events, the newest
//! PoseEstimate and every Path, SafetyField and WheelCommand, hands each to the core with the
//! time, publishes what it returns (MQTT while connected; the Goal and the InitialPose on the
//! shared memory always, [`Handover`]) and ticks it; every 30 s an info summary. At start a
//! controller that follows a path this adapter did not ask for is stopped
//! ([`Adapter::stop_foreign_path`]); at the end ([`Adapter::stop`]) `OFFLINE` is published
//! and the client disconnects cleanly, so that the broker does not send the last will.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use agv_config::Config;
use agv_config::fleet::Fleet;
use agv_ipc::{Bus, IpcError, Subscriber, Topic, shutdown_requested};
use agv_ipc_types::{Path, PoseEstimate, SafetyField, TrackingState, WheelCommand};
use agv_runtime::Periodic;
use crossbeam_channel::Receiver;
use rumqttc::{Client, QoS};
use tracing::{debug, info, warn};

use crate::core::Stats;
use crate::handover::Handover;
use crate::session::{MqttEvent, SessionError, drive_connection, mqtt_options};
use crate::{Channel, Core, Now, Output, topic};

/// Period of the info-level summary, s.
pub const SUMMARY_PERIOD_S: f64 = 30.0;

/// The loop's period.
pub const STEP: Duration = Duration::from_millis(10);

/// Why the adapter could not start.
#[derive(Debug)]
pub enum AdapterError {
    /// The bus or a topic could not be opened.
    Ipc(IpcError),
    /// The MQTT client cannot be set up from `[fleet]`.
    Session(SessionError),
    /// The MQTT thread could not be started.
    Thread(std::io::Error),
}

impl std::fmt::Display for AdapterError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Ipc(e) => write!(f, "{e}"),
            Self::Session(e) => write!(f, "{e}"),
            Self::Thread(e) => write!(f, "cannot start the MQTT thread: {e}"),
        }
    }
}

impl std::error::Error for AdapterError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Ipc(e) => Some(e),
            Self::Session(e) => Some(e),
            Self::Thread(e) => Some(e),
        }
    }
}

impl From<IpcError> for AdapterError {
    fn from(e: IpcError) -> Self {
        Self::Ipc(e)
    }
}

/// The core's time `t0` after its start: monotonic seconds, and the wall clock.
pub fn now(t0: Instant) -> Now {
    Now {
        mono_s: t0.elapsed().as_secs_f64(),
        unix_ms: SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_millis() as i64),
    }
}

/// The loop's own counters, beside the core's.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Counters {
    /// MQTT publications handed to the client.
    pub published: u64,
    /// MQTT publications the client refused (its queue full).
    pub publish_errors: u64,
    /// Samples that could not be received from the shared memory.
    pub receive_errors: u64,
}

/// What an order did, from the core's counters before and after it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OrderVerdict {
    /// Accepted (new or update).
    Accepted,
    /// Rejected (the error is in the state).
    Rejected,
}

/// The verdict on an order from the core's counters `before` and `after` it; `None` if
/// neither changed.
pub fn order_verdict(before: &Stats, after: &Stats) -> Option<OrderVerdict> {
    if after.orders_rejected > before.orders_rejected {
        Some(OrderVerdict::Rejected)
    } else if after.orders_accepted > before.orders_accepted {
        Some(OrderVerdict::Accepted)
    } else {
        None
    }
}

/// The adapter: the core and everything it is wired to.
pub struct Adapter<'a> {
    fleet: &'a Fleet,
    core: Core,
    client: Client,
    events: Receiver<MqttEvent>,
    stopping: Arc<AtomicBool>,
    thread: JoinHandle<()>,
    poses: Subscriber<PoseEstimate>,
    paths: Subscriber<Path>,
    commands: Subscriber<WheelCommand>,
    fields: Subscriber<SafetyField>,
    handover: Handover,
    order_topic: String,
    actions_topic: String,
    t0: Instant,
    connected: bool,
    counters: Counters,
    last_pose_stamp: u64,
    summary: Periodic,
    /// What the drained topics returned in one step, reused.
    outs: Vec<Output>,
    /// Last: the bus outlives its topics.
    _bus: Bus,
}

impl std::fmt::Debug for Adapter<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Adapter")
            .field("broker", &self.fleet.broker)
            .field("connected", &self.connected)
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

/// Runs the adapter until a stop request, then stops it cleanly.
pub fn run(config: &Config, fleet: &Fleet) -> Result<(), AdapterError> {
    let mut adapter = Adapter::start(config, fleet)?;
    adapter.stop_foreign_path();
    while !shutdown_requested() {
        adapter.step();
        std::thread::sleep(STEP);
    }
    adapter.stop();
    Ok(())
}

impl<'a> Adapter<'a> {
    /// Opens the topics, sets up the MQTT client with its last will and starts its thread.
    pub fn start(config: &Config, fleet: &'a Fleet) -> Result<Self, AdapterError> {
        let t0 = Instant::now();
        let bus = Bus::open("fleet-adapter")?;
        let goals = bus.publisher()?;
        let poses = bus.polling_subscriber()?;
        let paths = bus.polling_subscriber()?;
        let commands = bus.polling_subscriber()?;
        let initial_poses = bus.publisher()?;
        let fields = bus.polling_subscriber()?;
        // Goal ids from the wall clock (0.1 s units): a restarted adapter does not reuse the
        // id the planner holds (it would ignore the goal).
        let first_goal_id = (now(t0).unix_ms / 100) as u32;
        let mut core = Core::new(crate::params(config, fleet, first_goal_id), now(t0));
        let will = core.last_will(now(t0));
        let options = mqtt_options(fleet, &will).map_err(AdapterError::Session)?;
        let (client, connection) = Client::new(options, 256);
        let (tx, events) = crossbeam_channel::bounded(1024);
        let stopping = Arc::new(AtomicBool::new(false));
        let thread = {
            let (stopping, fleet) = (stopping.clone(), fleet.clone());
            std::thread::Builder::new()
                .name("mqtt".into())
                .spawn(move || drive_connection(connection, tx, stopping, fleet))
                .map_err(AdapterError::Thread)?
        };
        info!(
            broker = %fleet.broker,
            tls = !fleet.tls_ca.is_empty(),
            state = %topic(fleet, Channel::State),
            map_id = %fleet.map_id,
            "fleet adapter started"
        );
        Ok(Self {
            fleet,
            core,
            client,
            events,
            stopping,
            thread,
            poses,
            paths,
            commands,
            fields,
            handover: Handover::new(goals, initial_poses),
            order_topic: topic(fleet, Channel::Order),
            actions_topic: topic(fleet, Channel::InstantActions),
            t0,
            connected: false,
            counters: Counters::default(),
            last_pose_stamp: 0,
            summary: Periodic::new(SUMMARY_PERIOD_S, t0.elapsed().as_secs_f64()),
            outs: Vec::new(),
            _bus: bus,
        })
    }

    fn now(&self) -> Now {
        now(self.t0)
    }

    /// A controller that follows a path now follows one of an earlier run of this adapter
    /// (it died with an order in progress): stop it, the order's state is lost. Waits up to
    /// 300 ms for the controller's first WheelCommand.
    pub fn stop_foreign_path(&mut self) {
        let t_start = Instant::now();
        while t_start.elapsed() < Duration::from_millis(300) {
            if let Ok(Some(c)) = self.commands.recv_timeout(Duration::from_millis(50)) {
                if c.tracking() == Some(TrackingState::Tracking) {
                    warn!(
                        plan_id = c.plan_id,
                        "the controller follows a path this adapter did not ask for (an order of its previous run): stopping the vehicle"
                    );
                    let out = self.core.on_foreign_goal_at_start(self.now());
                    self.apply(out);
                }
                break;
            }
        }
    }

    /// One period of the loop.
    pub fn step(&mut self) {
        while let Ok(m) = self.events.try_recv() {
            self.on_mqtt(m);
        }
        match self.poses.latest() {
            Ok(Some(p)) if p.header.stamp_ns != self.last_pose_stamp => {
                self.last_pose_stamp = p.header.stamp_ns;
                let out = self.core.on_pose(self.now(), &p);
                self.apply(out);
            }
            Ok(_) => {}
            Err(e) => {
                self.counters.receive_errors += 1;
                debug!(%e, "PoseEstimate receive failed");
            }
        }
        let (t0, core, counters) = (self.t0, &mut self.core, &mut self.counters);
        let mut outs = std::mem::take(&mut self.outs);
        drain(&self.paths, counters, |p| {
            outs.push(core.on_path(now(t0), p))
        });
        drain(&self.fields, counters, |f| {
            outs.push(core.on_safety(now(t0), f))
        });
        drain(&self.commands, counters, |c| {
            let out = core.on_command(now(t0), c);
            if out != Output::default() {
                outs.push(out);
            }
        });
        for out in outs.drain(..) {
            self.apply(out);
        }
        self.outs = outs;
        let out = self.core.on_tick(self.now());
        self.apply(out);
        self.handover.flush(self.t0.elapsed().as_secs_f64());
        let _ = self.handover.goals.update_connections();
        if self.summary.due(self.t0.elapsed().as_secs_f64()) {
            self.log_summary();
        }
    }

    fn on_mqtt(&mut self, m: MqttEvent) {
        match m {
            MqttEvent::Connected => {
                self.connected = true;
                for t in [&self.order_topic, &self.actions_topic] {
                    if let Err(e) = self.client.try_subscribe(t.as_str(), QoS::AtLeastOnce) {
                        warn!(%e, topic = %t, "subscribe failed");
                    }
                }
                info!(broker = %self.fleet.broker, "connected: ONLINE, factsheet and state published");
                let out = self.core.on_connected(self.now());
                self.apply(out);
            }
            MqttEvent::Lost(e) => {
                self.connected = false;
                warn!(broker = %self.fleet.broker, %e, "connection to the broker lost");
            }
            MqttEvent::Message(t, payload) => {
                let out = if t == self.order_topic {
                    let before = self.core.stats();
                    let out = self.core.on_order(self.now(), &payload);
                    match order_verdict(&before, &self.core.stats()) {
                        Some(OrderVerdict::Rejected) => warn!(
                            bytes = payload.len(),
                            "order rejected (the error is in the state)"
                        ),
                        Some(OrderVerdict::Accepted) => {
                            info!(bytes = payload.len(), "order accepted");
                        }
                        None => {}
                    }
                    out
                } else if t == self.actions_topic {
                    info!(bytes = payload.len(), "instant actions received");
                    self.core.on_instant_actions(self.now(), &payload)
                } else {
                    debug!(topic = %t, "message on a topic not subscribed, ignored");
                    Output::default()
                };
                self.apply(out);
            }
        }
    }

    /// Carries out what the core returned: the Goal and InitialPose to the hand-over (sent
    /// at once), the MQTT publications while connected.
    fn apply(&mut self, out: Output) {
        let now_s = self.t0.elapsed().as_secs_f64();
        if let Some(g) = out.goal {
            self.handover.set_goal(g, now_s);
        }
        if let Some(p) = out.initial_pose {
            self.handover.set_initial_pose(p, now_s);
        }
        self.handover.flush(self.t0.elapsed().as_secs_f64());
        if !self.connected {
            return;
        }
        for p in out.publish {
            let qos = if p.qos1 {
                QoS::AtLeastOnce
            } else {
                QoS::AtMostOnce
            };
            match self
                .client
                .try_publish(topic(self.fleet, p.channel), qos, p.retain, p.payload)
            {
                Ok(()) => self.counters.published += 1,
                Err(e) => {
                    self.counters.publish_errors += 1;
                    debug!(%e, channel = p.channel.name(), "MQTT publish dropped");
                }
            }
        }
    }

    fn log_summary(&self) {
        let s = self.core.stats();
        info!(
            connected = self.connected,
            orders_accepted = s.orders_accepted,
            orders_rejected = s.orders_rejected,
            orders_finished = s.orders_finished,
            nodes_reached = s.nodes_reached,
            instant_actions = s.instant_actions,
            goals = self.handover.goals_published(),
            states = s.states,
            published = self.counters.published,
            publish_errors = self.counters.publish_errors,
            receive_errors = self.counters.receive_errors,
            "fleet adapter running"
        );
    }

    /// A clean stop: OFFLINE (retained), then the DISCONNECT that tells the broker not to
    /// send the last will; waits up to 2 s for the MQTT thread to end.
    pub fn stop(mut self) {
        self.stopping.store(true, Ordering::Relaxed);
        if self.connected {
            let off = self.core.on_stop(self.now());
            if let Err(e) = self.client.publish(
                topic(self.fleet, Channel::Connection),
                QoS::AtLeastOnce,
                true,
                off.payload,
            ) {
                warn!(%e, "OFFLINE not published");
            }
        }
        let _ = self.client.disconnect();
        let deadline = Instant::now() + Duration::from_secs(2);
        while !self.thread.is_finished() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        let s = self.core.stats();
        info!(
            orders_accepted = s.orders_accepted,
            orders_rejected = s.orders_rejected,
            orders_finished = s.orders_finished,
            nodes_reached = s.nodes_reached,
            published = self.counters.published,
            clean = self.thread.is_finished(),
            "fleet adapter stopped: OFFLINE sent, disconnected"
        );
    }
}

/// Hands every queued sample of `sub` to `on`; a receive error is counted and ends the
/// drain.
fn drain<T: Topic>(sub: &Subscriber<T>, counters: &mut Counters, mut on: impl FnMut(&T)) {
    loop {
        match sub.try_recv() {
            Ok(Some(s)) => on(&s),
            Ok(None) => return,
            Err(e) => {
                counters.receive_errors += 1;
                debug!(%e, "receive failed");
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_order_is_judged_by_the_counter_it_moved() {
        let before = Stats::default();
        let rejected = Stats {
            orders_rejected: 1,
            ..before
        };
        let accepted = Stats {
            orders_accepted: 1,
            ..before
        };
        assert_eq!(
            order_verdict(&before, &rejected),
            Some(OrderVerdict::Rejected)
        );
        assert_eq!(
            order_verdict(&before, &accepted),
            Some(OrderVerdict::Accepted)
        );
        assert_eq!(order_verdict(&before, &before), None);
    }
}
