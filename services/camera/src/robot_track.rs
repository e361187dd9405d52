//! The arm's pose between two robot-state samples: the camera's exposure falls between the
//! 28 ms ticks of `valii-sim`, so the pose is extrapolated from the last two states to the
//! capture time (at most one tick ahead), as the arm's motion is smooth at that scale.

use servo_geometry::{Transform, WorldMotion, apply_world_motion, world_motion_between};
use servo_messages::{PoseV1, RobotStateV1};

/// A transform from a wire pose.
pub fn from_wire(p: &PoseV1) -> Transform {
    servo_geometry::transform(p.translation, p.rotation)
}

/// A wire pose from a transform.
pub fn to_wire(h: &Transform) -> PoseV1 {
    let (translation, rotation) = servo_geometry::parts(h);
    PoseV1 {
        translation,
        rotation,
    }
}

/// The last two robot states.
#[derive(Debug, Clone, Default)]
pub struct RobotTrack {
    last: Option<RobotStateV1>,
    before: Option<RobotStateV1>,
}

impl RobotTrack {
    pub fn push(&mut self, s: RobotStateV1) {
        if let Some(l) = self.last {
            if s.time_ns <= l.time_ns {
                return;
            }
        }
        self.before = self.last.replace(s);
    }

    pub fn has_state(&self) -> bool {
        self.last.is_some()
    }

    /// Time of the newest state.
    pub fn last_time_ns(&self) -> Option<u64> {
        self.last.map(|s| s.time_ns)
    }

    /// The measured gripper pose `W_H_G` at `t_ns`.
    pub fn pose_at(&self, t_ns: u64) -> Option<Transform> {
        let last = self.last?;
        let h1 = from_wire(&last.measured);
        let Some(before) = self.before else {
            return Some(h1);
        };
        let span = last.time_ns.saturating_sub(before.time_ns);
        if span == 0 {
            return Some(h1);
        }
        let ahead = t_ns.saturating_sub(last.time_ns).min(span) as f64 / span as f64;
        let h0 = from_wire(&before.measured);
        let m = world_motion_between(&h0, &h1);
        let scaled = WorldMotion::from_vectors(m.translation * ahead, m.rotation_vector() * ahead);
        Some(apply_world_motion(&h1, &scaled))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(t_ms: u64, x: f64) -> RobotStateV1 {
        RobotStateV1 {
            time_ns: t_ms * 1_000_000,
            measured: PoseV1 {
                translation: [x, 0.0, 0.5],
                rotation: [0.0, 0.0, 0.0],
            },
            ..Default::default()
        }
    }

    #[test]
    fn extrapolates_at_most_one_tick() {
        let mut t = RobotTrack::default();
        assert!(t.pose_at(0).is_none());
        t.push(state(0, 0.0));
        assert_eq!(t.pose_at(10_000_000).unwrap().translation.x, 0.0);
        t.push(state(28, 0.028));
        let half = t.pose_at(42_000_000).unwrap().translation.x;
        assert!((half - 0.042).abs() < 1e-12, "{half}");
        let far = t.pose_at(1_000_000_000).unwrap().translation.x;
        assert!((far - 0.056).abs() < 1e-12, "{far}");
        // An old state is ignored.
        t.push(state(10, 5.0));
        assert!((t.pose_at(28_000_000).unwrap().translation.x - 0.028).abs() < 1e-12);
    }
}
