//! The arm's own limits on every correction: the next set point (the gripper's modelled pose
//! plus this tick's correction) must have a joint solution inside the configured joint ranges
//! (`safety.joint_limits_deg`, less `safety.joint_margin_deg`), away from the wrist singularity
//! (`|theta5|` at least `safety.wrist_singularity_deg`, plus the same margin: the arm follows
//! its set point with a lag, and the set point is rounded to the profile's units), and its
//! orientation within
//! `safety.orientation_cone_deg` of the start's. A correction that would cross one is cut to the
//! largest share of it that keeps the arm inside (by bisection); a set point already outside
//! (a start near a limit) may only move back in.
//!
//! The PUMA 560's kinematics are `servo_kinematics`'s, the tool point its wrist centre, as in
//! the simulator: the gripper pose control models is that frame in the arm's base frame.
//!
//! Real-time contract: no allocation, no panic (the inverse kinematics is closed form on the
//! stack); one solution of it per tick while the arm is inside its limits, at most 14 when a
//! correction has to be cut.

use servo_config::safety::SafetySection;
use servo_geometry::Transform;

use crate::WorldCorrection;

/// Why a correction was cut.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmLimit {
    /// A joint would pass its range (or no solution inside the ranges exists).
    JointLimit,
    /// `|theta5|` would fall below the singularity margin.
    Singularity,
    /// The orientation would leave the cone about the start's.
    Orientation,
}

/// How close a set point is to the arm's limits.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Margins {
    /// Smallest distance of a joint to its configured range's edge, radians (negative: outside).
    joint: f64,
    /// `|theta5|` less the singularity margin, radians.
    wrist: f64,
    /// The cone's half-angle less the angle from the start's orientation, radians.
    cone: f64,
    joints: [f64; 6],
}

impl Margins {
    fn inside(&self) -> bool {
        self.joint >= 0.0 && self.wrist >= 0.0 && self.cone >= 0.0
    }

    /// Which limit is the worst crossed.
    fn crossed(&self) -> Option<ArmLimit> {
        let worst = [
            (self.joint, ArmLimit::JointLimit),
            (self.wrist, ArmLimit::Singularity),
            (self.cone, ArmLimit::Orientation),
        ]
        .into_iter()
        .filter(|(m, _)| *m < 0.0)
        .min_by(|a, b| a.0.total_cmp(&b.0));
        worst.map(|(_, l)| l)
    }

    /// `self` is no worse than `before` on every limit `before` had crossed, and crosses no new
    /// one: moving back in.
    fn no_worse_than(&self, before: &Margins) -> bool {
        [
            (self.joint, before.joint),
            (self.wrist, before.wrist),
            (self.cone, before.cone),
        ]
        .iter()
        .all(|(now, was)| *now >= 0.0 || now >= was)
    }
}

/// The smallest joint, wrist and cone margins of the arm over a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmMargins {
    /// Degrees.
    pub min_joint_margin_deg: f64,
    /// Smallest `|theta5|`, degrees.
    pub min_abs_theta5_deg: f64,
}

/// The check of the next set point against the arm's limits.
#[derive(Debug, Clone)]
pub struct ArmGuard {
    ranges_rad: [(f64, f64); 6],
    wrist_rad: f64,
    cone_rad: f64,
    start: Transform,
    joints: [f64; 6],
    /// The start pose had a joint solution: without one (an unknown start pose) the check is
    /// off and says so.
    active: bool,
    min_joint_margin: f64,
    min_abs_theta5: f64,
}

impl ArmGuard {
    /// The guard for an arm starting at `w_h_g0`.
    pub fn new(s: &SafetySection, w_h_g0: &Transform) -> Self {
        let margin = s.joint_margin_deg.to_radians();
        let mut ranges_rad = [(0.0, 0.0); 6];
        for (r, [lo, hi]) in ranges_rad.iter_mut().zip(s.joint_limits_deg) {
            *r = (lo.to_radians() + margin, hi.to_radians() - margin);
        }
        // The nearest solution to the arm's usual posture: elbow up, wrist not flipped.
        let seed = [
            0.0,
            45f64.to_radians(),
            180f64.to_radians(),
            0.0,
            45f64.to_radians(),
            0.0,
        ];
        let (active, joints) = match servo_kinematics::ik(w_h_g0, &seed) {
            Ok(q) => (true, q),
            Err(_) => (false, seed),
        };
        let mut g = Self {
            ranges_rad,
            wrist_rad: (s.wrist_singularity_deg + s.joint_margin_deg).to_radians(),
            cone_rad: s.orientation_cone_deg.to_radians(),
            start: *w_h_g0,
            joints,
            active,
            min_joint_margin: f64::INFINITY,
            min_abs_theta5: f64::INFINITY,
        };
        if active && let Some(m) = g.margins(w_h_g0) {
            g.note(&m);
        }
        g
    }

    /// The start pose has a joint solution and the check runs.
    pub fn active(&self) -> bool {
        self.active
    }

    /// The joints of the last set point accepted, radians.
    pub fn joints(&self) -> [f64; 6] {
        self.joints
    }

    /// The smallest margins seen (infinite before the first set point).
    pub fn margins_seen(&self) -> ArmMargins {
        ArmMargins {
            min_joint_margin_deg: self.min_joint_margin.to_degrees(),
            min_abs_theta5_deg: self.min_abs_theta5.to_degrees(),
        }
    }

    fn margins(&self, pose: &Transform) -> Option<Margins> {
        let joints = servo_kinematics::ik(pose, &self.joints).ok()?;
        let mut joint = f64::INFINITY;
        for (q, (lo, hi)) in joints.iter().zip(self.ranges_rad) {
            joint = joint.min(q - lo).min(hi - q);
        }
        let cone = self.cone_rad - (pose.rotation * self.start.rotation.inverse()).angle();
        Some(Margins {
            joint,
            wrist: joints[4].abs() - self.wrist_rad,
            cone,
            joints,
        })
    }

    fn note(&mut self, m: &Margins) {
        self.joints = m.joints;
        self.min_joint_margin = self.min_joint_margin.min(m.joint);
        self.min_abs_theta5 = self.min_abs_theta5.min(m.joints[4].abs());
    }

    /// Bounds `c`, to be applied to the gripper at `w_h_g`; the limit that cut it, if one did.
    pub fn bound(
        &mut self,
        c: &WorldCorrection,
        w_h_g: &Transform,
    ) -> (WorldCorrection, Option<ArmLimit>) {
        if !self.active {
            return (*c, None);
        }
        // The usual tick: the next set point is inside, one inverse kinematics.
        let full = self.margins(&c.apply(w_h_g));
        if let Some(m) = full.filter(Margins::inside) {
            self.note(&m);
            return (*c, None);
        }
        // Outside (or no solution): allowed only back towards the inside of where it is now.
        let now = self.margins(w_h_g);
        let ok = |m: &Option<Margins>| match (m, &now) {
            (Some(m), _) if m.inside() => true,
            (Some(m), Some(before)) => m.no_worse_than(before),
            _ => false,
        };
        if ok(&full) {
            if let Some(m) = full {
                self.note(&m);
            }
            return (*c, None);
        }
        let why = full
            .and_then(|m| m.crossed())
            .unwrap_or(ArmLimit::JointLimit);
        // The largest share of the correction that stays acceptable.
        let (mut lo, mut hi) = (0.0, 1.0);
        let mut best = None;
        for _ in 0..12 {
            let mid = 0.5 * (lo + hi);
            let m = self.margins(&scaled(c, mid).apply(w_h_g));
            if ok(&m) {
                lo = mid;
                best = m;
            } else {
                hi = mid;
            }
        }
        if let Some(m) = best {
            self.note(&m);
        }
        (scaled(c, lo), Some(why))
    }
}

fn scaled(c: &WorldCorrection, k: f64) -> WorldCorrection {
    WorldCorrection {
        translation: c.translation * k,
        rotation: c.rotation * k,
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;

    fn start() -> Transform {
        let q = [0.0, 45f64, 180.0, 0.0, 45.0, 0.0].map(f64::to_radians);
        servo_kinematics::fk(&q)
    }

    fn rot(axis: Vector3<f64>, deg: f64) -> WorldCorrection {
        WorldCorrection {
            translation: Vector3::zeros(),
            rotation: axis * deg.to_radians(),
        }
    }

    #[test]
    fn a_small_correction_passes_untouched() {
        let s = SafetySection::default();
        let mut g = ArmGuard::new(&s, &start());
        assert!(g.active());
        let c = WorldCorrection {
            translation: Vector3::new(0.001, 0.0, -0.001),
            rotation: Vector3::new(0.0, 0.001, 0.0),
        };
        assert_eq!(g.bound(&c, &start()), (c, None));
    }

    #[test]
    fn the_wrist_singularity_is_not_crossed() {
        // theta5 = 45 degrees at the start: tilt the wrist towards 0 in steps until it stops.
        let s = SafetySection {
            wrist_singularity_deg: 30.0,
            orientation_cone_deg: 90.0,
            ..SafetySection::default()
        };
        let mut pose = start();
        let mut g = ArmGuard::new(&s, &pose);
        let q0 = g.joints()[4];
        // Find the rotation axis that lowers theta5.
        let mut axis = Vector3::zeros();
        for a in [Vector3::x(), Vector3::y(), -Vector3::x(), -Vector3::y()] {
            let mut t = g.clone();
            let (out, _) = t.bound(&rot(a, 1.0), &pose);
            let _ = out;
            if t.joints()[4].abs() < q0.abs() {
                axis = a;
                break;
            }
        }
        assert!(axis.norm() > 0.0, "no axis lowers theta5");
        let mut cut = 0;
        for _ in 0..100 {
            let (out, why) = g.bound(&rot(axis, 0.5), &pose);
            if why.is_some() {
                assert_eq!(why, Some(ArmLimit::Singularity));
                cut += 1;
            }
            pose = out.apply(&pose);
        }
        assert!(cut > 0, "the guard never cut");
        let m = g.margins_seen();
        // Kept the margin (2 degrees by default) away from the limit, too.
        assert!(m.min_abs_theta5_deg >= 32.0 - 1e-3, "{m:?}");
    }

    #[test]
    fn the_orientation_cone_holds_and_coming_back_is_allowed() {
        let s = SafetySection {
            orientation_cone_deg: 5.0,
            wrist_singularity_deg: 1.0,
            ..SafetySection::default()
        };
        let mut pose = start();
        let mut g = ArmGuard::new(&s, &pose);
        for _ in 0..40 {
            let (out, _) = g.bound(&rot(Vector3::z(), 0.5), &pose);
            pose = out.apply(&pose);
        }
        let angle = (pose.rotation * start().rotation.inverse())
            .angle()
            .to_degrees();
        assert!(angle <= 5.0 + 1e-6 && angle > 4.5, "{angle}");
        let back = rot(Vector3::z(), -0.5);
        assert_eq!(g.bound(&back, &pose), (back, None), "back into the cone");
    }

    #[test]
    fn an_unknown_start_turns_the_check_off() {
        let g = ArmGuard::new(&SafetySection::default(), &Transform::identity());
        assert!(!g.active());
    }
}
