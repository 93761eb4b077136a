//! fleet-adapter: the VDA 5050 2.1 interface of the vehicle, a thin loop around
//! [`agv_fleet_adapter::Core`].
//!
//! The MQTT connection (rumqttc's sync client) runs in its own thread, which hands the
//! broker's events to this loop over a channel and reconnects with back-off
//! (`fleet.reconnect_min_s` doubling up to `fleet.reconnect_max_s`). The loop, every 10 ms,
//! takes those events, the newest PoseEstimate and every Path, SafetyField and WheelCommand,
//! hands each to the core with the time, publishes what it returns (MQTT while connected; the
//! Goal and the InitialPose on the shared memory always) and ticks it. On SIGTERM/SIGINT it publishes `OFFLINE` and
//! disconnects cleanly; if it dies, the broker publishes the last will `CONNECTIONBROKEN`.
//!
//! The broker is `fleet.broker`, or `--broker` / `AGV_FLEET_BROKER` (how `agv run --broker`
//! reaches it through the launcher).

#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use agv_config::Config;
use agv_config::fleet::{Fleet, split_broker};
use agv_fleet_adapter::session::{Delivery, MqttEvent, Pending, drive_connection, mqtt_options};
use agv_fleet_adapter::{Channel, Core, Now, Output, topic};
use agv_ipc::{Bus, Publisher, Subscriber, shutdown_requested};
use agv_ipc_types::{
    Goal, GoalCommand, InitialPose, Path, PoseEstimate, SafetyField, WheelCommand,
};
use clap::Parser;
use crossbeam_channel::{Receiver, Sender};
use rumqttc::{Client, QoS};
use tracing::{debug, error, info, warn};

/// The VDA 5050 fleet adapter.
#[derive(Debug, Parser)]
#[command(name = "fleet-adapter", version, about)]
struct Args {
    /// The vehicle configuration (`[fleet]` is required; `[vehicle]` and `[controller]` are
    /// used for the factsheet and the goals).
    #[arg(long, default_value = "deploy/config/vehicle.toml")]
    config: PathBuf,
    /// The broker, `host:port`, instead of `fleet.broker`.
    #[arg(long, env = "AGV_FLEET_BROKER")]
    broker: Option<String>,
}

/// Period of the info-level summary.
const SUMMARY_PERIOD: Duration = Duration::from_secs(30);

fn now(t0: Instant) -> Now {
    Now {
        mono_s: t0.elapsed().as_secs_f64(),
        unix_ms: SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_millis() as i64),
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    agv_runtime::init_logging("fleet-adapter");
    let config = match agv_runtime::load_config(&args.config, "fleet-adapter") {
        Ok(c) => c,
        Err(code) => return code,
    };
    let Some(mut fleet) = config.fleet.clone() else {
        eprintln!(
            "fleet-adapter: configuration error: {}: no [fleet] table (the broker and the vehicle's VDA 5050 identity)",
            args.config.display()
        );
        return ExitCode::from(agv_config::EXIT_BAD_CONFIG as u8);
    };
    if let Some(b) = args.broker.filter(|b| !b.is_empty()) {
        if let Err(e) = split_broker(&b) {
            eprintln!("fleet-adapter: --broker / AGV_FLEET_BROKER: {e}");
            return ExitCode::from(agv_config::EXIT_BAD_CONFIG as u8);
        }
        fleet.broker = b;
    }
    match run(&config, &fleet) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            error!("{e}");
            eprintln!("fleet-adapter: {e}");
            ExitCode::from(1)
        }
    }
}

/// The loop's own counters, beside the core's.
#[derive(Debug, Default)]
struct Io {
    published: u64,
    publish_errors: u64,
    goals_published: u64,
    receive_errors: u64,
}

struct Ports<'a> {
    fleet: &'a Fleet,
    client: Client,
    goals: Publisher<Goal>,
    initial_poses: Publisher<InitialPose>,
    pending_goal: Pending<Goal>,
    pending_pose: Pending<InitialPose>,
    t0: Instant,
    connected: bool,
    io: Io,
}

impl Ports<'_> {
    fn apply(&mut self, out: Output) {
        let now_s = self.t0.elapsed().as_secs_f64();
        if let Some(g) = out.goal {
            self.pending_goal.set(g, now_s);
        }
        if let Some(p) = out.initial_pose {
            self.pending_pose.set(p, now_s);
        }
        self.flush_bus();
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
                Ok(()) => self.io.published += 1,
                Err(e) => {
                    self.io.publish_errors += 1;
                    debug!(%e, channel = p.channel.name(), "MQTT publish dropped");
                }
            }
        }
    }
}

impl Ports<'_> {
    /// Publishes the pending Goal and InitialPose ([`Pending`]: one that reached no
    /// subscriber is sent again on the next call, for up to 2 s).
    fn flush_bus(&mut self) {
        let now_s = self.t0.elapsed().as_secs_f64();
        let goals = &self.goals;
        match self.pending_goal.attempt(now_s, |g| goals.publish(g)) {
            Some((g, Delivery::Delivered(_))) => {
                self.io.goals_published += 1;
                info!(
                    goal_id = g.goal_id,
                    x = g.x,
                    y = g.y,
                    theta = g.theta,
                    cancel = g.command() == Some(GoalCommand::Cancel),
                    "goal published"
                );
            }
            Some((g, Delivery::GaveUp)) => warn!(
                goal_id = g.goal_id,
                "Goal reached no subscriber within 2 s: is the planner running?"
            ),
            Some((g, Delivery::Failed(e))) => warn!(%e, goal_id = g.goal_id, "Goal not published"),
            Some((_, Delivery::Retrying)) | None => {}
        }
        let poses = &self.initial_poses;
        match self.pending_pose.attempt(now_s, |p| poses.publish(p)) {
            Some((p, Delivery::Delivered(_))) => info!(
                pose_id = p.pose_id,
                x = p.x,
                y = p.y,
                theta = p.theta,
                "initPosition: InitialPose published"
            ),
            Some((p, Delivery::GaveUp)) => warn!(
                pose_id = p.pose_id,
                "InitialPose reached no subscriber within 2 s: is the estimator running?"
            ),
            Some((_, Delivery::Failed(e))) => warn!(%e, "InitialPose not published"),
            Some((_, Delivery::Retrying)) | None => {}
        }
    }
}

fn drain<T: agv_ipc::Topic>(sub: &Subscriber<T>, io: &mut Io, mut on: impl FnMut(&T)) {
    loop {
        match sub.try_recv() {
            Ok(Some(s)) => on(&s),
            Ok(None) => return,
            Err(e) => {
                io.receive_errors += 1;
                debug!(%e, "receive failed");
                return;
            }
        }
    }
}

fn run(config: &Config, fleet: &Fleet) -> Result<(), String> {
    let t0 = Instant::now();
    let bus = Bus::open("fleet-adapter").map_err(|e| e.to_string())?;
    let goals = bus.publisher::<Goal>().map_err(|e| e.to_string())?;
    let poses = bus
        .subscriber::<PoseEstimate>()
        .map_err(|e| e.to_string())?;
    let paths = bus.subscriber::<Path>().map_err(|e| e.to_string())?;
    let commands = bus
        .subscriber::<WheelCommand>()
        .map_err(|e| e.to_string())?;
    let initial_poses = bus.publisher::<InitialPose>().map_err(|e| e.to_string())?;
    let fields = bus.subscriber::<SafetyField>().map_err(|e| e.to_string())?;
    // Goal ids from the wall clock (0.1 s units): a restarted adapter does not reuse the id
    // the planner holds (it would ignore the goal).
    let first_goal_id = (now(t0).unix_ms / 100) as u32;
    let mut core = Core::new(
        agv_fleet_adapter::params(config, fleet, first_goal_id),
        now(t0),
    );
    let will = core.last_will(now(t0));
    let options = mqtt_options(fleet, &will).map_err(|e| e.to_string())?;
    let (client, connection) = Client::new(options, 256);
    let (tx, rx): (Sender<MqttEvent>, Receiver<MqttEvent>) = crossbeam_channel::bounded(1024);
    let stopping = Arc::new(AtomicBool::new(false));
    let thread = {
        let (stopping, fleet) = (stopping.clone(), fleet.clone());
        std::thread::Builder::new()
            .name("mqtt".into())
            .spawn(move || drive_connection(connection, tx, stopping, fleet))
            .map_err(|e| format!("cannot start the MQTT thread: {e}"))?
    };
    let order_topic = topic(fleet, Channel::Order);
    let actions_topic = topic(fleet, Channel::InstantActions);
    info!(
        broker = %fleet.broker,
        tls = !fleet.tls_ca.is_empty(),
        state = %topic(fleet, Channel::State),
        map_id = %fleet.map_id,
        "fleet adapter started"
    );
    let mut ports = Ports {
        fleet,
        client,
        goals,
        initial_poses,
        pending_goal: Pending::default(),
        pending_pose: Pending::default(),
        t0,
        connected: false,
        io: Io::default(),
    };
    // A controller that follows a path now follows one of an earlier run of this adapter (it
    // died with an order in progress): stop it, the order's state is lost.
    let t_start = Instant::now();
    while t_start.elapsed() < Duration::from_millis(300) {
        if let Ok(Some(c)) = commands.recv_timeout(Duration::from_millis(50)) {
            if c.tracking() == Some(agv_ipc_types::TrackingState::Tracking) {
                warn!(
                    plan_id = c.plan_id,
                    "the controller follows a path this adapter did not ask for (an order of its previous run): stopping the vehicle"
                );
                let out = core.on_foreign_goal_at_start(now(t0));
                ports.apply(out);
            }
            break;
        }
    }
    let mut last_pose_stamp = 0u64;
    let mut last_summary = Instant::now();
    while !shutdown_requested() {
        while let Ok(m) = rx.try_recv() {
            match m {
                MqttEvent::Connected => {
                    ports.connected = true;
                    for t in [&order_topic, &actions_topic] {
                        if let Err(e) = ports.client.try_subscribe(t.as_str(), QoS::AtLeastOnce) {
                            warn!(%e, topic = %t, "subscribe failed");
                        }
                    }
                    info!(broker = %fleet.broker, "connected: ONLINE, factsheet and state published");
                    let out = core.on_connected(now(t0));
                    ports.apply(out);
                }
                MqttEvent::Lost(e) => {
                    ports.connected = false;
                    warn!(broker = %fleet.broker, %e, "connection to the broker lost");
                }
                MqttEvent::Message(t, payload) => {
                    let out = if t == order_topic {
                        let s = core.stats();
                        let out = core.on_order(now(t0), &payload);
                        let after = core.stats();
                        if after.orders_rejected > s.orders_rejected {
                            warn!(
                                bytes = payload.len(),
                                "order rejected (the error is in the state)"
                            );
                        } else if after.orders_accepted > s.orders_accepted {
                            info!(bytes = payload.len(), "order accepted");
                        }
                        out
                    } else if t == actions_topic {
                        info!(bytes = payload.len(), "instant actions received");
                        core.on_instant_actions(now(t0), &payload)
                    } else {
                        debug!(topic = %t, "message on a topic not subscribed, ignored");
                        Output::default()
                    };
                    ports.apply(out);
                }
            }
        }
        match poses.latest() {
            Ok(Some(p)) if p.header.stamp_ns != last_pose_stamp => {
                last_pose_stamp = p.header.stamp_ns;
                let out = core.on_pose(now(t0), &p);
                ports.apply(out);
            }
            Ok(_) => {}
            Err(e) => {
                ports.io.receive_errors += 1;
                debug!(%e, "PoseEstimate receive failed");
            }
        }
        let mut outs = Vec::new();
        drain(&paths, &mut ports.io, |p| {
            outs.push(core.on_path(now(t0), p))
        });
        drain(&fields, &mut ports.io, |f| {
            outs.push(core.on_safety(now(t0), f))
        });
        drain(&commands, &mut ports.io, |c| {
            let out = core.on_command(now(t0), c);
            if out != Output::default() {
                outs.push(out);
            }
        });
        for out in outs {
            ports.apply(out);
        }
        let out = core.on_tick(now(t0));
        ports.apply(out);
        ports.flush_bus();
        let _ = ports.goals.update_connections();
        if last_summary.elapsed() >= SUMMARY_PERIOD {
            last_summary = Instant::now();
            let s = core.stats();
            info!(
                connected = ports.connected,
                orders_accepted = s.orders_accepted,
                orders_rejected = s.orders_rejected,
                orders_finished = s.orders_finished,
                nodes_reached = s.nodes_reached,
                instant_actions = s.instant_actions,
                goals = ports.io.goals_published,
                states = s.states,
                published = ports.io.published,
                publish_errors = ports.io.publish_errors,
                receive_errors = ports.io.receive_errors,
                "fleet adapter running"
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    // A clean stop: OFFLINE (retained), then the DISCONNECT that tells the broker not to send
    // the last will.
    stopping.store(true, Ordering::Relaxed);
    if ports.connected {
        let off = core.on_stop(now(t0));
        if let Err(e) = ports.client.publish(
            topic(fleet, Channel::Connection),
            QoS::AtLeastOnce,
            true,
            off.payload,
        ) {
            warn!(%e, "OFFLINE not published");
        }
    }
    let _ = ports.client.disconnect();
    let deadline = Instant::now() + Duration::from_secs(2);
    while !thread.is_finished() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
    }
    let s = core.stats();
    info!(
        orders_accepted = s.orders_accepted,
        orders_rejected = s.orders_rejected,
        orders_finished = s.orders_finished,
        nodes_reached = s.nodes_reached,
        published = ports.io.published,
        clean = thread.is_finished(),
        "fleet adapter stopped: OFFLINE sent, disconnected"
    );
    Ok(())
}
