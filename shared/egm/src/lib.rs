//! servo-egm: ABB's Externally Guided Motion (EGM) over UDP, both ends. In position guidance
//! the controller sends `EgmRobot` every 4 ms (header seqno and tm, the arm's feedBack and
//! planned pose, motor, EGM and RAPID states, whether the pose has converged on the target);
//! the sensor (our host) answers `EgmSensor` with a pose target. There is no echo and no
//! late-packet counter: the controller moves toward the newest target it has, keeps the last
//! one while none comes, and stops EGM when none has come for `EGMSetupUC`'s `\CommTimeout`.
//! In path correction the sensor sends `EgmSensorPathCorr` (an offset of the programmed
//! path), about every 48 ms.
//!
//! The messages are abbegm's (prost-generated from ABB's egm.proto). Layers, each in its own
//! module: [`wire`] (a bounded, non-allocating protobuf wire reader), [`values`] (the plain
//! `Copy` values the messages carry), `read` (egm.proto's shared sub-messages, read),
//! [`robot`] (the controller's message: read without allocating, written with prost for the
//! simulator), [`sensor`] (the host's messages: written with prost into a fixed buffer, read
//! without allocating for the simulator), [`host`] (the host's protocol state and counters,
//! sans I/O), [`driver`] (the host on a UDP socket). The simulator (`egm-sim`) uses the same
//! code for the controller's end.
//!
//! Everything after construction ([`EgmHost::new`], [`UdpHost::bind`], [`RobotWriter::new`])
//! is usable from a real-time thread: nothing allocates (`tests/no_alloc.rs`), blocks other
//! than the receive with a deadline, or panics (`tests/prop.rs`).
//!
//! # Examples
//!
//! ```
//! use servo_egm::{EgmHost, Header, MciState, MessageType, Motion, CartesianPose, PoseTarget,
//!                 RobotMsg, RobotWriter, parse_sensor};
//!
//! // The controller's message, as egm-sim writes it.
//! let robot = RobotMsg {
//!     header: Header { seqno: Some(41), tm: Some(164), mtype: MessageType::Data },
//!     feedback: Some(Motion {
//!         cartesian: Some(CartesianPose {
//!             pos: Some([500.0, 0.0, 800.0]),
//!             orient: Some([0.0, 0.0, 1.0, 0.0]),
//!             euler: None,
//!         }),
//!         ..Default::default()
//!     }),
//!     mci_state: Some(MciState::Running),
//!     ..Default::default()
//! };
//! let mut datagram = [0u8; 512];
//! let n = RobotWriter::new().write(&robot, &mut datagram).unwrap();
//!
//! let mut host = EgmHost::new();
//! let req = host.on_datagram(0, &datagram[..n]).unwrap();
//! assert_eq!(req.robot.feedback_pose().unwrap().0, &[500.0, 0.0, 800.0]);
//! let mut out = [0u8; 512];
//! let target = PoseTarget { pos_mm: [500.5, 0.0, 800.0], orient: [0.0, 0.0, 1.0, 0.0] };
//! let (seqno, m) = host.reply_pose(&target, None, &mut out).unwrap();
//! assert_eq!(seqno, 41);
//! let sensor = parse_sensor(&out[..m]).unwrap();
//! assert_eq!(sensor.planned.unwrap().cartesian.unwrap().pos, Some([500.5, 0.0, 800.0]));
//! ```

pub mod driver;
pub mod error;
pub mod host;
pub(crate) mod read;
pub mod robot;
pub mod sensor;
pub mod values;
pub mod wire;

/// The messages as abbegm generates them from egm.proto (for tests and tools that want prost's
/// own encoding and decoding).
pub use abbegm::msg;

/// The generic host (its driver, errors and control-link parts) the protocol builds on.
pub use servo_udp_host as udp_host;

pub use driver::{Arrival, DriverCounters, MAX_DATAGRAM, UdpHost};
pub use error::{DriverError, OpenError, ParseError, ReplyError, WireErrorKind, WriteError};
pub use host::{EgmHost, HostCounters, Request, Sequence};
pub use robot::{RobotMsg, RobotWriter, parse_robot};
pub use sensor::{
    Inbound, PathCorrMsg, SensorMsg, SensorWriter, SpeedRef, parse_inbound, parse_path_corr,
    parse_sensor,
};
pub use values::{
    CartesianPose, Clock, Header, Joints, MAX_JOINTS, MciState, MessageType, Motion, MotorState,
    PathCorr, PoseTarget, RapidExecState,
};

/// EGM's position-guidance cycle: the motion task runs at 250 Hz.
pub const CYCLE_MS: u32 = 4;
