//! `[fleet]`: the VDA 5050 fleet adapter (MQTT to a master control).
//!
//! The table is optional: without it no fleet adapter runs. With it, `fleet-adapter`
//! connects to `broker` and speaks VDA 5050 2.1 on the topics
//! `{interface_name}/v2/{manufacturer}/{serial_number}/...`.

use serde::{Deserialize, Serialize};

/// The fleet adapter's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Fleet {
    /// MQTT broker, `host:port`.
    pub broker: String,
    /// First element of every topic (the standard's `interfaceName`).
    pub interface_name: String,
    /// The vehicle's manufacturer, as in the topics and every header.
    pub manufacturer: String,
    /// The vehicle's serial number, as in the topics and every header.
    pub serial_number: String,
    /// The map the vehicle's positions are on (`mapId` of orders and of `agvPosition`).
    pub map_id: String,
    /// `state` is published at least this often, s (and at once on every event).
    pub state_interval_s: f64,
    /// `visualization` period, s (0: none).
    pub visualization_interval_s: f64,
    /// Where a node gives no `allowedDeviationXY` (or 0), the vehicle counts as on the node
    /// within this distance, m (the first node of a new order must be this near).
    pub default_deviation_xy_m: f64,
    /// Reconnection back-off to the broker: the first delay, s (doubles per failure).
    pub reconnect_min_s: f64,
    /// Reconnection back-off: the longest delay, s.
    pub reconnect_max_s: f64,
    /// MQTT keep-alive, s.
    pub keep_alive_s: f64,
    /// MQTT client id; empty: `{manufacturer}-{serial_number}`.
    pub client_id: String,
    /// TLS: the CA certificate (PEM) the broker's certificate is checked against; empty: no
    /// TLS (plain TCP).
    pub tls_ca: String,
    /// TLS client authentication: the client certificate (PEM); empty: none.
    pub tls_cert: String,
    /// TLS client authentication: the client key (PEM), with `tls_cert`.
    pub tls_key: String,
    /// A file whose first line is the MQTT user name and second line the password; empty:
    /// no credentials. (Not in this file, so the configuration can be shared.)
    pub credentials_file: String,
}

impl Default for Fleet {
    fn default() -> Self {
        Self {
            broker: "127.0.0.1:1883".into(),
            interface_name: "uagv".into(),
            manufacturer: "agv-gateway".into(),
            serial_number: "agv-1".into(),
            map_id: "map".into(),
            state_interval_s: 30.0,
            visualization_interval_s: 0.1,
            default_deviation_xy_m: 0.5,
            reconnect_min_s: 0.5,
            reconnect_max_s: 10.0,
            keep_alive_s: 5.0,
            client_id: String::new(),
            tls_ca: String::new(),
            tls_cert: String::new(),
            tls_key: String::new(),
            credentials_file: String::new(),
        }
    }
}

impl Fleet {
    /// The broker split into host and port, or what is wrong with it.
    pub fn broker_host_port(&self) -> Result<(String, u16), BrokerAddressError> {
        split_broker(&self.broker)
    }

    /// The MQTT client id to use.
    pub fn client_id(&self) -> String {
        if self.client_id.is_empty() {
            format!("{}-{}", self.manufacturer, self.serial_number)
        } else {
            self.client_id.clone()
        }
    }
}

/// Why a broker address is not `host:port`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BrokerAddressError {
    /// The address as given.
    pub address: String,
    /// What is wrong with it.
    pub problem: BrokerAddressProblem,
}

/// What is wrong with a broker address ([`BrokerAddressError`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BrokerAddressProblem {
    /// No `:` before the port.
    NoPort,
    /// Nothing before the `:`.
    EmptyHost,
    /// The port is not a number 1-65535.
    BadPort,
    /// Port 0.
    PortZero,
}

impl std::fmt::Display for BrokerAddressError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let what = match self.problem {
            BrokerAddressProblem::NoPort => "expected host:port",
            BrokerAddressProblem::EmptyHost => "expected host:port, the host is empty",
            BrokerAddressProblem::BadPort => "expected host:port, the port is not a number 1-65535",
            BrokerAddressProblem::PortZero => "expected host:port, port 0",
        };
        write!(f, "{what} (got {:?})", self.address)
    }
}

impl std::error::Error for BrokerAddressError {}

/// Splits `host:port` (an IPv6 host in brackets: `[::1]:1883`).
pub fn split_broker(s: &str) -> Result<(String, u16), BrokerAddressError> {
    let fail = |problem| BrokerAddressError {
        address: s.to_string(),
        problem,
    };
    let (host, port) = s
        .rsplit_once(':')
        .ok_or_else(|| fail(BrokerAddressProblem::NoPort))?;
    let host = host.trim_start_matches('[').trim_end_matches(']');
    if host.is_empty() {
        return Err(fail(BrokerAddressProblem::EmptyHost));
    }
    let port: u16 = port
        .parse()
        .map_err(|_| fail(BrokerAddressProblem::BadPort))?;
    if port == 0 {
        return Err(fail(BrokerAddressProblem::PortZero));
    }
    Ok((host.to_string(), port))
}

/// Checks `[fleet]`; the error is the dotted key and what is wrong.
pub(crate) fn validate(f: &Fleet) -> Result<(), (String, String)> {
    let err = |k: &str, m: String| Err((format!("fleet.{k}"), m));
    if let Err(e) = f.broker_host_port() {
        return err("broker", e.to_string());
    }
    for (key, value) in [
        ("interface_name", &f.interface_name),
        ("manufacturer", &f.manufacturer),
        ("serial_number", &f.serial_number),
    ] {
        // A topic level: no wildcard, no separator, not empty.
        if value.is_empty() || value.contains(['/', '+', '#']) {
            return err(
                key,
                format!("must be a non-empty MQTT topic level without / + # (got {value:?})"),
            );
        }
    }
    if f.map_id.is_empty() {
        return err("map_id", "must not be empty".into());
    }
    for (key, v) in [
        ("state_interval_s", f.state_interval_s),
        ("default_deviation_xy_m", f.default_deviation_xy_m),
        ("reconnect_min_s", f.reconnect_min_s),
        ("reconnect_max_s", f.reconnect_max_s),
        ("keep_alive_s", f.keep_alive_s),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return err(key, format!("must be > 0 (got {v})"));
        }
    }
    if f.state_interval_s > 30.0 {
        return err(
            "state_interval_s",
            format!(
                "must be <= 30 (VDA 5050: a state at least every 30 s; got {})",
                f.state_interval_s
            ),
        );
    }
    if !(f.visualization_interval_s.is_finite() && f.visualization_interval_s >= 0.0) {
        return err(
            "visualization_interval_s",
            format!("must be >= 0 (got {})", f.visualization_interval_s),
        );
    }
    if f.reconnect_max_s < f.reconnect_min_s {
        return err(
            "reconnect_max_s",
            format!(
                "must be >= reconnect_min_s ({} < {})",
                f.reconnect_max_s, f.reconnect_min_s
            ),
        );
    }
    if f.tls_cert.is_empty() != f.tls_key.is_empty() {
        return err(
            if f.tls_cert.is_empty() {
                "tls_cert"
            } else {
                "tls_key"
            },
            "tls_cert and tls_key go together (client authentication)".into(),
        );
    }
    if !f.tls_cert.is_empty() && f.tls_ca.is_empty() {
        return err(
            "tls_ca",
            "a client certificate needs TLS: set tls_ca".into(),
        );
    }
    Ok(())
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn brokers_are_split_or_refused_with_the_reason() {
        assert_eq!(
            split_broker("127.0.0.1:1883"),
            Ok(("127.0.0.1".into(), 1883))
        );
        assert_eq!(split_broker("[::1]:8883"), Ok(("::1".into(), 8883)));
        let problem = |s: &str| split_broker(s).map_err(|e| e.problem);
        assert_eq!(problem("localhost"), Err(BrokerAddressProblem::NoPort));
        assert_eq!(problem("h:0"), Err(BrokerAddressProblem::PortZero));
        assert_eq!(problem("h:99999"), Err(BrokerAddressProblem::BadPort));
        assert_eq!(problem(":1883"), Err(BrokerAddressProblem::EmptyHost));
        let e = split_broker(":1883").unwrap_err().to_string();
        assert!(
            e.contains("host is empty") && e.contains("\":1883\""),
            "{e}"
        );
    }

    #[test]
    fn a_bad_fleet_table_names_its_key() {
        let bad = Fleet {
            serial_number: "a/b".into(),
            ..Fleet::default()
        };
        assert_eq!(validate(&bad).unwrap_err().0, "fleet.serial_number");
        let bad = Fleet {
            state_interval_s: 60.0,
            ..Fleet::default()
        };
        assert_eq!(validate(&bad).unwrap_err().0, "fleet.state_interval_s");
        let bad = Fleet {
            tls_cert: "c.pem".into(),
            ..Fleet::default()
        };
        assert_eq!(validate(&bad).unwrap_err().0, "fleet.tls_key");
        assert_eq!(validate(&Fleet::default()), Ok(()));
    }
}
