//! The arm's pose between two robot-state samples: the camera's exposure falls between the
//! 28 ms ticks of `valii-sim`. Each state gives the measured pose at the tick and the set point
//! the arm follows from then on, so the pose at a later time is the measured one moved towards
//! the set point by the arm's response, `G_arm(s) = 1/((1 + 0.003 s)(1 + 0.005 s))`, taken
//! here as its step response from rest (the arm's velocity at the tick is not published).

use servo_geometry::{Transform, WorldMotion, apply_world_motion, world_motion_between};
use servo_messages::RobotStateV1;

/// The last two robot states.
#[derive(Debug, Clone, Default)]
pub struct RobotTrack {
    last: Option<RobotStateV1>,
}

impl RobotTrack {
    pub fn push(&mut self, s: RobotStateV1) {
        if self.last.is_some_and(|l| s.time_ns <= l.time_ns) {
            return;
        }
        self.last = Some(s);
    }

    /// The gripper pose `W_H_G` at `t_ns` (at most one tick after the newest state).
    pub fn pose_at(&self, t_ns: u64) -> Option<Transform> {
        let last = self.last?;
        let measured = last.measured.to_transform();
        let set_point = last.commanded.to_transform();
        let dt = t_ns.saturating_sub(last.time_ns).min(TICK_NS) as f64 * 1e-9;
        let f = arm_step_response(dt);
        let m = world_motion_between(&measured, &set_point);
        let part = WorldMotion::from_vectors(m.translation * f, m.rotation_vector() * f);
        Some(apply_world_motion(&measured, &part))
    }
}

/// The longest extrapolation, one tick.
const TICK_NS: u64 = 28_000_000;

/// Step response of `1/((1 + t1 s)(1 + t2 s))` at `t` seconds.
fn arm_step_response(t: f64) -> f64 {
    let (t1, t2) = (0.003, 0.005);
    1.0 - (t2 * (-t / t2).exp() - t1 * (-t / t1).exp()) / (t2 - t1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use servo_messages::PoseV1;

    fn state(t_ms: u64, x: f64, set: f64) -> RobotStateV1 {
        RobotStateV1 {
            time_ns: t_ms * 1_000_000,
            measured: PoseV1 {
                translation: [x, 0.0, 0.5],
                rotation: [0.0, 0.0, 0.0],
            },
            commanded: PoseV1 {
                translation: [set, 0.0, 0.5],
                rotation: [0.0, 0.0, 0.0],
            },
            ..Default::default()
        }
    }

    #[test]
    fn follows_the_arm_towards_its_set_point() {
        let mut t = RobotTrack::default();
        assert!(t.pose_at(0).is_none());
        t.push(state(0, 0.0, 0.002));
        let at = |t: &RobotTrack, ms: u64| t.pose_at(ms * 1_000_000).unwrap().translation.x;
        assert_eq!(at(&t, 0), 0.0);
        // Half way after about 6.5 ms, nearly there after a tick.
        assert!((at(&t, 6) - 0.001).abs() < 0.0002, "{}", at(&t, 6));
        assert!((at(&t, 28) - 0.002).abs() < 0.00002, "{}", at(&t, 28));
        assert!((at(&t, 1000) - at(&t, 28)).abs() < 1e-15);
        // An old state is ignored.
        t.push(state(28, 0.002, 0.002));
        t.push(state(10, 5.0, 5.0));
        assert!((at(&t, 28) - 0.002).abs() < 1e-12);
    }

    #[test]
    fn step_response_is_monotone_from_zero_to_one() {
        assert!(arm_step_response(0.0).abs() < 1e-12);
        let mut prev = 0.0;
        for k in 1..100 {
            let v = arm_step_response(k as f64 * 1e-3);
            assert!(v > prev && v <= 1.0);
            prev = v;
        }
        assert!(arm_step_response(0.1) > 0.9999);
    }
}
