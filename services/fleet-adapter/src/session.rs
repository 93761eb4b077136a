//! The adapter's MQTT session and its shared-memory hand-over, apart from the loop
//! ([`crate::adapter`]): the client's options from `[fleet]` ([`mqtt_options`]), the thread that drives
//! the connection and reconnects with back-off ([`drive_connection`]), and the rule for a Goal
//! or InitialPose that reached no subscriber yet ([`Pending`]: sent again until it reaches
//! one, for [`BUS_RETRY_S`]).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use agv_config::fleet::{BrokerAddressError, Fleet};
use crossbeam_channel::Sender;
use rumqttc::{Event, Incoming, LastWill, MqttOptions, Outgoing, QoS, TlsConfiguration, Transport};
use tracing::{debug, warn};

use crate::{Channel, Publication, topic};

/// How long a Goal or InitialPose that reached no subscriber is sent again, s (a publisher's
/// first sample can go out before the subscriber's connection is made).
pub const BUS_RETRY_S: f64 = 2.0;

/// Why the MQTT client cannot be set up from `[fleet]`.
#[derive(Debug)]
pub enum SessionError {
    /// `fleet.broker` is not `host:port`.
    Broker(BrokerAddressError),
    /// A file named by the key cannot be read (the key, the path, why).
    File(&'static str, String, std::io::Error),
    /// `fleet.credentials_file`'s first line (the user name) is empty.
    EmptyUser(String),
}

impl std::fmt::Display for SessionError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SessionError::Broker(e) => write!(f, "fleet.broker: {e}"),
            SessionError::File(key, path, e) => write!(f, "fleet.{key}: {path}: {e}"),
            SessionError::EmptyUser(path) => write!(
                f,
                "fleet.credentials_file: {path}: the first line (the user name) is empty"
            ),
        }
    }
}

impl std::error::Error for SessionError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SessionError::Broker(e) => Some(e),
            SessionError::File(_, _, e) => Some(e),
            SessionError::EmptyUser(_) => None,
        }
    }
}

/// The client's options: the broker, the client id, keep-alive, a clean session, the last
/// will `will` (retained, QoS 1, on the connection topic), the credentials (first line the
/// user, second the password) and TLS (CA, optional client certificate and key) when
/// configured.
pub fn mqtt_options(fleet: &Fleet, will: &Publication) -> Result<MqttOptions, SessionError> {
    let (host, port) = fleet.broker_host_port().map_err(SessionError::Broker)?;
    let mut o = MqttOptions::new(fleet.client_id(), host, port);
    o.set_keep_alive(Duration::from_secs_f64(fleet.keep_alive_s.max(1.0)))
        .set_clean_session(true)
        .set_max_packet_size(1 << 20, 1 << 20)
        .set_last_will(LastWill::new(
            topic(fleet, Channel::Connection),
            will.payload.clone(),
            QoS::AtLeastOnce,
            true,
        ));
    let read = |key: &'static str, path: &str| {
        std::fs::read(path).map_err(|e| SessionError::File(key, path.to_string(), e))
    };
    if !fleet.credentials_file.is_empty() {
        let bytes = read("credentials_file", &fleet.credentials_file)?;
        let text = String::from_utf8_lossy(&bytes);
        let mut lines = text.lines();
        let user = lines.next().unwrap_or("").trim();
        let pass = lines.next().unwrap_or("").trim_end_matches('\r');
        if user.is_empty() {
            return Err(SessionError::EmptyUser(fleet.credentials_file.clone()));
        }
        o.set_credentials(user, pass);
    }
    if !fleet.tls_ca.is_empty() {
        let ca = read("tls_ca", &fleet.tls_ca)?;
        let client_auth = if fleet.tls_cert.is_empty() {
            None
        } else {
            Some((
                read("tls_cert", &fleet.tls_cert)?,
                read("tls_key", &fleet.tls_key)?,
            ))
        };
        // rumqttc is built without a rustls crypto provider: ours is ring (deprecated in
        // rustls 0.23.48 for its lack of post-quantum key exchange; aws-lc-rs, which has it,
        // needs cmake and a large C build).
        #[allow(deprecated)]
        let _ = rustls::crypto::ring::default_provider().install_default();
        o.set_transport(Transport::tls_with_config(TlsConfiguration::Simple {
            ca,
            alpn: None,
            client_auth,
        }));
    }
    Ok(o)
}

/// What the MQTT thread tells the loop.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MqttEvent {
    /// The broker accepted the connection (CONNACK).
    Connected,
    /// The connection went down (rumqttc's reason); the thread reconnects.
    Lost(String),
    /// A message arrived: its topic and payload.
    Message(String, Vec<u8>),
}

/// The MQTT thread's body: drives `connection`, forwards its events to `tx`, reconnects with
/// back-off (`fleet.reconnect_min_s` doubling up to `fleet.reconnect_max_s`). Returns when
/// `stopping` is set and the connection ends or the client disconnects, or when the loop's
/// end of `tx` is gone.
pub fn drive_connection(
    mut connection: rumqttc::Connection,
    tx: Sender<MqttEvent>,
    stopping: Arc<AtomicBool>,
    fleet: Fleet,
) {
    let mut backoff = agv_runtime::Backoff::new(fleet.reconnect_min_s, fleet.reconnect_max_s);
    let mut up = false;
    for event in connection.iter() {
        match event {
            Ok(Event::Incoming(Incoming::ConnAck(_))) => {
                up = true;
                backoff.reset();
                if tx.send(MqttEvent::Connected).is_err() {
                    return;
                }
            }
            Ok(Event::Incoming(Incoming::Publish(p))) => {
                if tx
                    .send(MqttEvent::Message(p.topic.clone(), p.payload.to_vec()))
                    .is_err()
                {
                    return;
                }
            }
            Ok(Event::Outgoing(Outgoing::Disconnect)) if stopping.load(Ordering::Relaxed) => {
                return;
            }
            Ok(_) => {}
            Err(e) => {
                if stopping.load(Ordering::Relaxed) {
                    return;
                }
                let delay = backoff.next_delay_s();
                if up {
                    up = false;
                    let _ = tx.send(MqttEvent::Lost(e.to_string()));
                } else {
                    debug!(%e, broker = %fleet.broker, "broker not reachable");
                }
                warn!(broker = %fleet.broker, %e, retry_in_s = delay, "MQTT connection down, reconnecting");
                std::thread::sleep(Duration::from_secs_f64(delay));
            }
        }
    }
}

/// A sample for the shared memory (a Goal, an InitialPose) until it reaches a subscriber.
#[derive(Debug, Clone, PartialEq)]
pub struct Pending<T> {
    item: Option<(T, f64)>,
}

impl<T> Default for Pending<T> {
    fn default() -> Self {
        Pending { item: None }
    }
}

/// What became of a [`Pending`] sample at an attempt.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Delivery<E> {
    /// It reached this many subscribers: done.
    Delivered(usize),
    /// It reached none; it is sent again at the next attempt (not returned by
    /// [`Pending::attempt`], which keeps the sample).
    Retrying,
    /// It reached none for [`BUS_RETRY_S`]: dropped.
    GaveUp,
    /// Publishing failed: dropped.
    Failed(E),
}

impl<T> Pending<T> {
    /// `item` is to be sent, from `now_s` on (it replaces one not sent yet).
    pub fn set(&mut self, item: T, now_s: f64) {
        self.item = Some((item, now_s));
    }

    /// Whether a sample waits.
    pub fn is_pending(&self) -> bool {
        self.item.is_some()
    }

    /// Sends the waiting sample, if any, with `send` (which returns the subscribers it
    /// reached). Returns the sample with what became of it when that is final (delivered,
    /// given up, failed); `None` when nothing waits or it stays for the next attempt.
    pub fn attempt<E>(
        &mut self,
        now_s: f64,
        send: impl FnOnce(&T) -> Result<usize, E>,
    ) -> Option<(T, Delivery<E>)> {
        let (item, since) = self.item.take()?;
        let outcome = match send(&item) {
            Ok(n) if n > 0 => Delivery::Delivered(n),
            Ok(_) if now_s - since < BUS_RETRY_S => Delivery::Retrying,
            Ok(_) => Delivery::GaveUp,
            Err(e) => Delivery::Failed(e),
        };
        if matches!(outcome, Delivery::Retrying) {
            self.item = Some((item, since));
            return None;
        }
        Some((item, outcome))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sample_is_sent_again_until_it_reaches_a_subscriber_for_two_seconds() {
        let mut p = Pending::default();
        assert!(
            p.attempt(0.0, |_: &u32| Ok::<_, ()>(1)).is_none(),
            "nothing waits"
        );
        p.set(7u32, 10.0);
        assert_eq!(p.attempt(10.0, |_| Ok::<_, ()>(0)), None);
        assert_eq!(p.attempt(11.9, |_| Ok::<_, ()>(0)), None);
        assert!(p.is_pending());
        assert_eq!(
            p.attempt(11.95, |g| Ok::<_, ()>(usize::from(*g == 7))),
            Some((7, Delivery::Delivered(1)))
        );
        assert!(!p.is_pending());
        // Nobody for 2 s: given up, not kept for ever.
        p.set(8, 20.0);
        assert_eq!(p.attempt(21.0, |_| Ok::<_, ()>(0)), None);
        assert_eq!(
            p.attempt(22.0, |_| Ok::<_, ()>(0)),
            Some((8, Delivery::GaveUp))
        );
        assert!(!p.is_pending());
        // A failure drops it at once; a newer sample replaces one not sent yet.
        p.set(9, 30.0);
        assert_eq!(
            p.attempt(30.0, |_| Err("loan")),
            Some((9, Delivery::Failed("loan")))
        );
        p.set(10, 40.0);
        p.set(11, 40.5);
        assert_eq!(
            p.attempt(41.0, |g| Ok::<_, ()>(*g as usize)),
            Some((11, Delivery::Delivered(11)))
        );
    }

    fn fleet() -> Fleet {
        let sim =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/config/sim.toml");
        agv_config::load(&sim)
            .expect("sim.toml")
            .fleet
            .expect("sim.toml's [fleet]")
    }

    #[test]
    fn unreadable_and_empty_credentials_name_the_key_and_the_file() {
        let will = Publication {
            channel: Channel::Connection,
            payload: b"{}".to_vec(),
            retain: true,
            qos1: true,
        };
        let mut f = fleet();
        f.credentials_file = "/nonexistent/agv-credentials".into();
        let e = mqtt_options(&f, &will).unwrap_err();
        assert!(matches!(e, SessionError::File("credentials_file", _, _)));
        assert!(
            e.to_string()
                .starts_with("fleet.credentials_file: /nonexistent/agv-credentials: "),
            "{e}"
        );
        let dir = std::env::temp_dir().join(format!("agv-session-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("credentials");
        std::fs::write(&file, "\nsecret\n").unwrap();
        f.credentials_file = file.display().to_string();
        let e = mqtt_options(&f, &will).unwrap_err();
        assert!(matches!(e, SessionError::EmptyUser(_)), "{e}");
        std::fs::write(&file, "vehicle\nsecret\n").unwrap();
        assert!(mqtt_options(&f, &will).is_ok());
        f.broker = "no-port".into();
        assert!(matches!(
            mqtt_options(&f, &will),
            Err(SessionError::Broker(_))
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
