//! [`PumaArm`]: the PUMA 560 of `servo-arm` moved each cycle by the correction in force and
//! its state handed to a publisher (the iceoryx2 robot state the camera and control read).
//!
//! Runs in the simulators' cycle: no allocation, no panic (a set point without a joint
//! solution is refused and counted; the arm keeps the last one).

use nalgebra::{Isometry3, Vector3};
use servo_arm::{AlterLimits, Arm};
use servo_config::link::AlterFrame;
use servo_messages::{PoseV1, RobotStateV1};

/// The robot's own limits already bound what reaches the arm (RSI's limiting objects, EGM's
/// speed limit): the arm applies none of ALTER's.
const UNLIMITED: AlterLimits = AlterLimits {
    max_step_m: f64::INFINITY,
    max_step_rad: f64::INFINITY,
    max_total_m: f64::INFINITY,
    max_total_rad: f64::INFINITY,
};

/// The PUMA and where its state goes.
pub struct PumaArm {
    arm: Arm,
    step_s: f64,
    publish: Box<dyn FnMut(&RobotStateV1)>,
    cycles: u64,
    /// Set points refused for want of a joint solution.
    pub refused: u64,
}

impl std::fmt::Debug for PumaArm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PumaArm")
            .field("cycles", &self.cycles)
            .field("refused", &self.refused)
            .finish_non_exhaustive()
    }
}

impl PumaArm {
    /// The arm at rest at `start_joints_deg`, integrated in steps of `step_s`; `publish` gets
    /// its state every cycle.
    pub fn new(
        start_joints_deg: [f64; 6],
        step_s: f64,
        publish: Box<dyn FnMut(&RobotStateV1)>,
    ) -> Result<Self, servo_kinematics::IkError> {
        Ok(Self {
            arm: Arm::new(start_joints_deg, [0.0; 3], 0.0)?,
            step_s,
            publish,
            cycles: 0,
            refused: 0,
        })
    }

    /// The arm's measured pose now.
    pub fn measured(&self) -> Isometry3<f64> {
        self.arm.measured()
    }

    /// Its commanded pose (the set point).
    pub fn commanded(&self) -> Isometry3<f64> {
        self.arm.commanded()
    }

    /// Its joints, degrees.
    pub fn joints_deg(&self) -> [f64; 6] {
        self.arm.joints().map(f64::to_degrees)
    }

    /// One cycle: the arm runs `dt_s` (0 on the first) on the set point before, then takes the
    /// correction from its start pose in force now (`dp` metres, `dr` a rotation vector, in
    /// `frame`), and its state is published, stamped `now_ns`.
    pub fn cycle(
        &mut self,
        dp: Vector3<f64>,
        dr: Vector3<f64>,
        frame: AlterFrame,
        dt_s: f64,
        now_ns: u64,
    ) {
        if dt_s > 0.0 {
            self.arm.integrate(dt_s, self.step_s);
            self.cycles += 1;
        }
        if self.arm.apply(dp, dr, false, frame, &UNLIMITED).is_err() {
            self.refused += 1;
        }
        let state = RobotStateV1 {
            tick: self.cycles,
            time_ns: now_ns,
            commanded: PoseV1::from(&self.arm.commanded()),
            measured: PoseV1::from(&self.arm.measured()),
            alter_on: 1,
            consecutive_misses: 0,
        };
        (self.publish)(&state);
    }
}
