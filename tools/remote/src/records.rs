//! What crosses the network, as JSON: each stream's record wrapped in [`Sent`] (the bridge's
//! clocks at the moment it sent it), a cell's [`CellInfo`], a command's [`CommandAnswer`].
//! JSON so that any Zenoh tool (`z_sub`, a Python script) reads it without our types.

use serde::{Deserialize, Serialize, de::DeserializeOwned};

/// A record as the bridge sent it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sent<T> {
    /// The bridge's wall clock (CLOCK_REALTIME) when it sent the record, ns since 1970: the
    /// age of a record on another machine, as far as the two clocks agree (NTP, PTP).
    pub unix_ns: u64,
    /// The bridge's CLOCK_MONOTONIC when it sent it: comparable with the record's own stamps
    /// (`request_ns`, `publish_ns`, ...) and, on the same machine, with the reader's clock.
    pub mono_ns: u64,
    pub data: T,
}

impl<T: Serialize> Sent<T> {
    /// `data` stamped now.
    pub fn now(data: T) -> Self {
        Self {
            unix_ns: unix_ns(),
            mono_ns: monotonic_ns(),
            data,
        }
    }

    /// As JSON bytes.
    pub fn to_json(&self) -> Vec<u8> {
        // Our records are plain numbers and strings: serialising them cannot fail.
        serde_json::to_vec(self).unwrap_or_default()
    }
}

impl<T: DeserializeOwned> Sent<T> {
    /// A record from the bytes of a sample on `key`, or what is wrong with them.
    pub fn from_json(key: &str, bytes: &[u8]) -> anyhow::Result<Self> {
        serde_json::from_slice(bytes)
            .map_err(|e| anyhow::anyhow!("{key}: not a record of this version of servo: {e}"))
    }
}

/// What a cell's bridge says of the cell (`servo/cells/C/info`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CellInfo {
    /// The cell's name in the key space.
    pub cell: String,
    /// `system.name`.
    pub name: String,
    /// `system.service_prefix`.
    pub service_prefix: String,
    /// The machine's host name.
    pub host: String,
    /// `link.robot` (`valii`, `kuka-rsi`, `abb-egm`).
    pub robot: String,
    pub bridge_pid: u32,
    /// Commands accepted from other machines.
    pub allow_commands: bool,
    /// JPEG frames forwarded per second (0: none).
    pub frames_hz: f64,
}

/// The answer to a command.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CommandAnswer {
    pub accepted: bool,
    /// What the supervisor said, or why the bridge refused.
    pub message: String,
}

/// CLOCK_REALTIME, ns since 1970.
pub fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// CLOCK_MONOTONIC, ns (the clock of every stamp in the cell's records).
pub use servo_rt::monotonic_ns;

/// This machine's host name (what [`CellInfo::host`] holds), empty when unknown.
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use servo_messages::ControlTelemetryV1;

    #[test]
    fn a_record_round_trips_and_a_bad_one_is_named() {
        let t = ControlTelemetryV1 {
            tick: 42,
            correction: [1e-4, 0.0, 0.0, 0.0, 0.0, 2e-5],
            ..ControlTelemetryV1::default()
        };
        let s = Sent::now(t);
        let back: Sent<ControlTelemetryV1> = Sent::from_json("k", &s.to_json()).unwrap();
        assert_eq!(back, s);
        assert!(back.unix_ns > 1_700_000_000_000_000_000);
        let e = Sent::<ControlTelemetryV1>::from_json("servo/cells/a/telemetry", b"{\"x\":1}")
            .unwrap_err();
        assert!(e.to_string().contains("servo/cells/a/telemetry"), "{e}");
    }
}
