//! The PUMA 560 of `valii-sim` (the arm model the simulators share, [`servo_arm::Arm`]: inverse kinematics on
//! every set point and the response `G_arm(s)`) moved by EGM's set point, and its state
//! published on `<prefix>/robot_state` (`RobotStateV1`), which the synthetic camera renders from
//! and control reads its start pose from, as valii-sim and rsi-sim do.
//!
//! The set point (base frame, mm) becomes the arm's correction from its start pose each cycle,
//! in valii-sim's world frame (translation added, rotation on the left). The arm's own limits
//! are not applied: EGM's speed limit already was. A set point without a joint solution is
//! refused and the arm keeps the last one (counted).

use nalgebra::{Isometry3, Translation3, Vector3};
use servo_config::link::AlterFrame;
use servo_messages::RobotStateV1;
use servo_udp_sim::PumaArm;

use crate::controller::Reported;
use crate::motion::Frame;
use crate::run::ArmModel;

/// A pose in metres as EGM's frame (mm).
pub fn frame_of(h: &Isometry3<f64>) -> Frame {
    Frame {
        p: h.translation.vector * 1e3,
        r: h.rotation,
    }
}

/// The PUMA and the start pose EGM's set points are taken from.
#[derive(Debug)]
pub struct Puma {
    arm: PumaArm,
    start: Isometry3<f64>,
}

impl Puma {
    /// The arm at rest at `start_joints_deg`, integrated in steps of `step_s`; `publish` gets
    /// its state every cycle.
    pub fn new(
        start_joints_deg: [f64; 6],
        step_s: f64,
        publish: Box<dyn FnMut(&RobotStateV1)>,
    ) -> Result<Self, servo_kinematics::IkError> {
        Ok(Self::from_arm(PumaArm::new(
            start_joints_deg,
            step_s,
            publish,
        )?))
    }

    /// The arm `arm` (e.g. servo-udp-sim's system PUMA), its start pose where it is now.
    pub fn from_arm(arm: PumaArm) -> Self {
        Self {
            start: arm.measured(),
            arm,
        }
    }

    /// The start pose (the arm's pose now).
    pub fn pose(&self) -> Frame {
        frame_of(&self.arm.measured())
    }

    /// Set points refused for want of a joint solution.
    pub fn refused(&self) -> u64 {
        self.arm.refused
    }
}

impl ArmModel for Puma {
    fn cycle(&mut self, setpoint: &Frame, dt_s: f64, now_ns: u64) -> Reported {
        let sp = Isometry3::from_parts(Translation3::from(setpoint.p * 1e-3), setpoint.r);
        let dp: Vector3<f64> = sp.translation.vector - self.start.translation.vector;
        let dr = (sp.rotation * self.start.rotation.inverse()).scaled_axis();
        self.arm.cycle(dp, dr, AlterFrame::World, dt_s, now_ns);
        Reported {
            actual: frame_of(&self.arm.measured()),
            joints: Some(self.arm.joints_deg()),
        }
    }
}
