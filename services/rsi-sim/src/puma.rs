//! The PUMA 560 of `valii-sim` (the arm model the simulators share, [`servo_arm::Arm`]: inverse kinematics on
//! every set point and the response `G_arm(s)`) moved by RSI's corrections, and its state
//! published on `<prefix>/robot_state` (`RobotStateV1`), which the synthetic camera renders from
//! and control reads its start pose from, as valii-sim does.
//!
//! The correction in force (absolute, from the start pose; after HOLDON and the rate limits)
//! becomes the arm's accumulated correction each cycle: in BASE as valii-sim's world frame
//! (translation added, rotation on the left), in TOOL as its tool frame. The arm's own
//! per-cycle and total limits are not applied here: RSI's limiting objects already did. A set
//! point without a joint solution is refused and the arm keeps the last one (counted).

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use servo_config::link::AlterFrame;
use servo_messages::RobotStateV1;
use servo_rsi::{Joints, Pose};
use servo_udp_sim::PumaArm;

use crate::arm::CorrFrame;
use crate::controller::Reported;
use crate::run::ArmModel;

/// A pose in metres as RSI's mm and degrees (A, B, C: Z-Y'-X'').
pub fn pose_of(h: &nalgebra::Isometry3<f64>) -> Pose {
    let (roll, pitch, yaw) = h.rotation.euler_angles();
    let t = h.translation.vector * 1e3;
    Pose {
        x: t.x,
        y: t.y,
        z: t.z,
        a: yaw.to_degrees(),
        b: pitch.to_degrees(),
        c: roll.to_degrees(),
    }
}

/// The PUMA and the frame RSI's corrections are in.
#[derive(Debug)]
pub struct Puma {
    arm: PumaArm,
    frame: AlterFrame,
}

impl Puma {
    /// The arm at rest at `start_joints_deg`, integrated in steps of `step_s`; `publish` gets
    /// its state every cycle.
    pub fn new(
        start_joints_deg: [f64; 6],
        step_s: f64,
        frame: CorrFrame,
        publish: Box<dyn FnMut(&RobotStateV1)>,
    ) -> Result<Self, servo_kinematics::IkError> {
        Ok(Self::from_arm(
            PumaArm::new(start_joints_deg, step_s, publish)?,
            frame,
        ))
    }

    /// The start pose (the arm's pose now), as RSI reports it.
    /// The arm `arm` (e.g. servo-udp-sim's system PUMA) corrected in `frame`.
    pub fn from_arm(arm: PumaArm, frame: CorrFrame) -> Self {
        Self {
            arm,
            frame: match frame {
                CorrFrame::Base => AlterFrame::World,
                CorrFrame::Tool => AlterFrame::Tool,
            },
        }
    }

    pub fn pose(&self) -> Pose {
        pose_of(&self.arm.measured())
    }

    /// Set points refused for want of a joint solution.
    pub fn refused(&self) -> u64 {
        self.arm.refused
    }
}

impl ArmModel for Puma {
    fn cycle(&mut self, total: &[f64; 6], dt_s: f64, now_ns: u64) -> Reported {
        let dp = Vector3::new(total[0], total[1], total[2]) * 1e-3;
        let [a, b, c] = [total[3], total[4], total[5]].map(f64::to_radians);
        let dr = UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(c, b, a))
            .scaled_axis();
        self.arm.cycle(dp, dr, self.frame, dt_s, now_ns);
        Reported {
            rist: pose_of(&self.arm.measured()),
            rsol: pose_of(&self.arm.commanded()),
            joints: Some(Joints(self.arm.joints_deg())),
        }
    }
}
