//! `link.port`: where the controller is (its simulator, a serial device, a UDP controller).

use serde::{Deserialize, Serialize};

/// `link.port`: where the controller is.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Port {
    /// `"sim"`: the robot's simulator, started by the supervisor.
    #[default]
    Simulator,
    /// A serial device, the VAL II's line (`/dev/ttyUSB0`, `/dev/serial/by-id/...`).
    Serial(std::path::PathBuf),
    /// `"udp"`: a real KUKA RSI or ABB EGM controller, sending to the host's `listen` address.
    Udp,
}

impl Port {
    /// A real controller (not the simulator).
    pub fn is_real(&self) -> bool {
        *self != Port::Simulator
    }

    /// The serial device, when the port is one.
    pub fn serial(&self) -> Option<&std::path::Path> {
        match self {
            Port::Serial(p) => Some(p),
            _ => None,
        }
    }
}

impl std::fmt::Display for Port {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Port::Simulator => f.write_str("sim"),
            Port::Serial(p) => write!(f, "{}", p.display()),
            Port::Udp => f.write_str("udp"),
        }
    }
}

impl TryFrom<String> for Port {
    type Error = String;

    fn try_from(s: String) -> Result<Self, Self::Error> {
        match s.as_str() {
            "" => {
                Err("expected \"sim\", a serial device path or \"udp\", got an empty string".into())
            }
            "sim" => Ok(Port::Simulator),
            "udp" => Ok(Port::Udp),
            _ => Ok(Port::Serial(s.into())),
        }
    }
}

impl From<Port> for String {
    fn from(p: Port) -> String {
        p.to_string()
    }
}
