//! `link.robot`: which controller the correction stream talks to, and what differs per robot
//! that its name alone decides.

use serde::{Deserialize, Serialize};

/// The controller on the other end of the correction stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Robot {
    /// Unimation VAL II, ALTER over RS-232 (`link.port`, `[link.profile]`), 28 ms tick.
    #[default]
    Valii,
    /// KUKA RSI: XML over UDP (`[link.rsi]`), a 4 or 12 ms tick.
    KukaRsi,
    /// ABB EGM: protobuf over UDP (`[link.egm]`), position guidance at a 4 ms tick.
    AbbEgm,
}

/// What differs per robot and is known from its name alone; what needs its section is on
/// [`LinkSection`] (the tick, the silence limit). The supervisor's `backend` module adds the
/// simulator's arguments and summary.
impl Robot {
    /// Every robot, in the order the docs list them.
    pub const ALL: [Robot; 3] = [Robot::Valii, Robot::KukaRsi, Robot::AbbEgm];

    /// The name as written in the configuration and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Robot::Valii => "valii",
            Robot::KukaRsi => "kuka-rsi",
            Robot::AbbEgm => "abb-egm",
        }
    }

    /// The robot from its configuration name.
    pub fn from_name(name: &str) -> Option<Robot> {
        Robot::ALL.into_iter().find(|r| r.name() == name)
    }

    /// The protocol's short name: control's announcement (`rsi udp ADDR:PORT`), the `servo
    /// link` flag.
    pub fn protocol(self) -> &'static str {
        match self {
            Robot::Valii => "alter",
            Robot::KukaRsi => "rsi",
            Robot::AbbEgm => "egm",
        }
    }

    /// In the operator's words: "the VAL II", "the KUKA controller (RSI)".
    pub fn controller(self) -> &'static str {
        match self {
            Robot::Valii => "the VAL II",
            Robot::KukaRsi => "the KUKA controller (RSI)",
            Robot::AbbEgm => "the ABB controller (EGM)",
        }
    }

    /// Its name in a log line: "VAL II", "KUKA RSI", "ABB EGM".
    pub fn label(self) -> &'static str {
        match self {
            Robot::Valii => "VAL II",
            Robot::KukaRsi => "KUKA RSI",
            Robot::AbbEgm => "ABB EGM",
        }
    }

    /// Its simulator's binary (also the simulator's process and log name).
    pub fn simulator(self) -> &'static str {
        match self {
            Robot::Valii => "valii-sim",
            Robot::KukaRsi => "rsi-sim",
            Robot::AbbEgm => "egm-sim",
        }
    }

    /// Corrections go over UDP (the host listens, the controller sends first), not a serial
    /// port.
    pub fn is_udp(self) -> bool {
        self != Robot::Valii
    }
}
