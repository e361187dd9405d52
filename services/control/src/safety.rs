//! The safety layer between the control law and the arm: every correction passes through it on
//! its way to the serial line.
//!
//! - per-tick limits on translation and rotation (both scaled by one factor: the direction of
//!   the six-vector is kept);
//! - a limit on the change of the correction from one tick to the next (no jerk at the arm,
//!   whatever the law asks: a step of the desired pose, a pose after a gap);
//! - accumulated limits since ALTER began (per translation axis, and the total rotation angle);
//! - a workspace box for the gripper position;
//!
//! (the accumulated limits and the box, like the arm guard after this layer, are hard stops:
//! they cut what the change limit let through, so a gripper driven into one stops at its edge
//! within a tick, faster than the change limit alone would slow it; the tests of
//! `services/control/tests/rt_loop_safety.rs` measure it);
//!
//! - an outlier gate on pose samples: a pose that jumps further than the configured distance from
//!   the last accepted one is refused; after a gap longer than the pose timeout (a vision
//!   restart, say) a new pose is accepted only once a second one agrees with it, so one stray
//!   estimate cannot start a motion.
//!
//! The pose timeout and the ramps down to hold and back up live in the control core; this layer
//! only bounds what reaches the arm. Real-time contract: no allocation, no blocking, no panic;
//! non-finite input gives a zero correction.

use nalgebra::Vector3;
use servo_config::safety::SafetySection;
use servo_geometry::{Transform, axis_angle};

use crate::WorldCorrection;

/// What the layer did to one correction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Limited {
    /// Scaled down by the per-tick limit.
    pub step_clipped: bool,
    /// Cut by the accumulated limit.
    pub total_clipped: bool,
    /// Cut by the workspace box.
    pub workspace_clipped: bool,
    /// Its change from the last tick's correction was limited.
    pub change_limited: bool,
    /// Input was not finite: replaced by zero.
    pub non_finite: bool,
}

impl Limited {
    pub fn any(&self) -> bool {
        self.step_clipped
            || self.total_clipped
            || self.workspace_clipped
            || self.change_limited
            || self.non_finite
    }
}

/// SafetyLimits on corrections.
#[derive(Debug, Clone)]
pub struct SafetyLimits {
    max_step_m: f64,
    max_step_rad: f64,
    max_total_m: f64,
    max_total_rad: f64,
    max_change_m: f64,
    max_change_rad: f64,
    box_min: Vector3<f64>,
    box_max: Vector3<f64>,
    total_t: Vector3<f64>,
    total_r: nalgebra::UnitQuaternion<f64>,
    /// The last correction let through.
    last: WorldCorrection,
    /// The box is kept this far inside on every side: how far the modelled pose may be from
    /// the arm's by the next reading of its pose (its drift), metres.
    box_margin_m: f64,
}

impl SafetyLimits {
    pub fn new(s: &SafetySection) -> Self {
        Self {
            max_step_m: s.max_step_mm * 1e-3,
            max_step_rad: s.max_step_deg.to_radians(),
            max_total_m: s.max_total_mm * 1e-3,
            max_total_rad: s.max_total_deg.to_radians(),
            max_change_m: s.max_step_change_mm * 1e-3,
            max_change_rad: s.max_step_change_deg.to_radians(),
            box_min: Vector3::from(s.workspace_min_m),
            box_max: Vector3::from(s.workspace_max_m),
            total_t: Vector3::zeros(),
            total_r: nalgebra::UnitQuaternion::identity(),
            last: WorldCorrection::zero(),
            box_margin_m: 0.0,
        }
    }

    /// Keeps the workspace box `m` metres inside (the arm's drift from the modelled pose, as
    /// the controller's readings of it show).
    pub fn set_workspace_margin(&mut self, m: f64) {
        self.box_margin_m = if m.is_finite() {
            m.clamp(0.0, 0.05)
        } else {
            0.0
        };
    }

    /// Largest translation per tick, metres.
    pub fn max_step_m(&self) -> f64 {
        self.max_step_m
    }

    /// Largest rotation per tick, radians.
    pub fn max_step_rad(&self) -> f64 {
        self.max_step_rad
    }

    /// Accumulated translation (m) and rotation angle (rad) since the start.
    pub fn totals(&self) -> (Vector3<f64>, f64) {
        (self.total_t, self.total_r.angle())
    }

    /// Tell the layer what was sent after it (a later stage cut the correction), so the next
    /// change is measured from that.
    pub fn sent(&mut self, c: &WorldCorrection) {
        self.last = *c;
    }

    /// Bounds `c`, to be applied to the gripper at `w_h_g`, and accounts for it.
    pub fn limit(&mut self, c: &WorldCorrection, w_h_g: &Transform) -> (WorldCorrection, Limited) {
        let mut flags = Limited::default();
        let mut t = c.translation;
        let mut r = c.rotation;
        if !(t.iter().chain(r.iter()).all(|v| v.is_finite())) {
            flags.non_finite = true;
            self.last = WorldCorrection::zero();
            return (WorldCorrection::zero(), flags);
        }
        // Per tick: translation and rotation scaled by one factor, so that the step keeps the
        // direction of the commanded screw motion (scaling them apart bends the camera's path
        // and can swing the target out of view during a large step).
        let tn = t.norm();
        let rn = r.norm();
        let scale = (self.max_step_m / tn.max(1e-300))
            .min(self.max_step_rad / rn.max(1e-300))
            .min(1.0);
        if scale < 1.0 {
            t *= scale;
            r *= scale;
            flags.step_clipped = true;
        }
        // The change from the last tick's correction, again by one factor.
        let (dt, dr) = (t - self.last.translation, r - self.last.rotation);
        let k = (self.max_change_m / dt.norm().max(1e-300))
            .min(self.max_change_rad / dr.norm().max(1e-300))
            .min(1.0);
        if k < 1.0 {
            t = self.last.translation + dt * k;
            r = self.last.rotation + dr * k;
            flags.change_limited = true;
        }
        // Accumulated translation, per axis; and the workspace box.
        let p = w_h_g.translation.vector;
        for i in 0..3 {
            let total = self.total_t[i] + t[i];
            let bounded = total.clamp(-self.max_total_m, self.max_total_m);
            if bounded != total {
                t[i] = bounded - self.total_t[i];
                flags.total_clipped = true;
            }
            // The workspace box.
            let next = p[i] + t[i];
            let (lo, hi) = (
                self.box_min[i] + self.box_margin_m,
                self.box_max[i] - self.box_margin_m,
            );
            // Never further out; and when the pose is outside (a reading of the arm showed it
            // had drifted there), back in at the per-tick limit at most.
            if next > hi {
                t[i] = t[i].min((hi - p[i]).max(-self.max_step_m));
                flags.workspace_clipped = true;
            } else if next < lo {
                t[i] = t[i].max((lo - p[i]).min(self.max_step_m));
                flags.workspace_clipped = true;
            }
        }
        // Accumulated rotation angle: shrink the step until the total stays inside.
        let step_q = axis_angle::from_vector(&r);
        let new_total = step_q * self.total_r;
        if new_total.angle() > self.max_total_rad && new_total.angle() > self.total_r.angle() {
            // Keep only the part of the step that does not grow the total angle past the limit.
            let mut lo = 0.0;
            let mut hi = 1.0;
            for _ in 0..30 {
                let mid = 0.5 * (lo + hi);
                let q = axis_angle::from_vector(&(r * mid)) * self.total_r;
                if q.angle() > self.max_total_rad {
                    hi = mid
                } else {
                    lo = mid
                }
            }
            r *= lo;
            flags.total_clipped = true;
        }
        self.total_t += t;
        self.total_r = axis_angle::from_vector(&r) * self.total_r;
        let out = WorldCorrection {
            translation: t,
            rotation: r,
        };
        self.last = out;
        (out, flags)
    }
}

/// What the gate said of a pose sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GateVerdict {
    /// Use it.
    Accept,
    /// Too far from the last accepted pose: refused.
    Outlier,
    /// First pose after a gap: held back until a second one agrees.
    Confirming,
}

/// The outlier gate on pose samples (camera frame).
#[derive(Debug, Clone)]
pub struct PoseGate {
    max_jump_m: f64,
    max_jump_rad: f64,
    gap_ns: u64,
    last: Option<(Transform, u64)>,
    candidate: Option<Transform>,
    consecutive_outliers: u32,
}

impl PoseGate {
    pub fn new(s: &SafetySection) -> Self {
        Self {
            max_jump_m: s.outlier_mm * 1e-3,
            max_jump_rad: s.outlier_deg.to_radians(),
            gap_ns: (s.pose_timeout_s * 1e9) as u64,
            last: None,
            candidate: None,
            consecutive_outliers: 0,
        }
    }

    fn close(&self, a: &Transform, b: &Transform) -> bool {
        let (dt, dr) = servo_geometry::distance(a, b);
        dt <= self.max_jump_m && dr <= self.max_jump_rad
    }

    /// Judges the pose `c_h_o` captured at `capture_ns`.
    pub fn check(&mut self, c_h_o: &Transform, capture_ns: u64) -> GateVerdict {
        let fresh =
            matches!(self.last, Some((_, t)) if capture_ns.saturating_sub(t) <= self.gap_ns);
        if fresh {
            let (last, _) = self.last.unwrap_or((*c_h_o, capture_ns));
            if self.close(&last, c_h_o) {
                self.last = Some((*c_h_o, capture_ns));
                self.consecutive_outliers = 0;
                return GateVerdict::Accept;
            }
            self.consecutive_outliers += 1;
            // A run of outliers that agree with each other is the new truth (the object was
            // moved by hand, say): re-acquire through confirmation.
            if self.consecutive_outliers >= 3 {
                self.last = None;
            }
            return GateVerdict::Outlier;
        }
        // After a gap (or at the start): two poses that agree.
        match self.candidate.take() {
            Some(c) if self.close(&c, c_h_o) => {
                self.last = Some((*c_h_o, capture_ns));
                self.consecutive_outliers = 0;
                GateVerdict::Accept
            }
            _ => {
                self.candidate = Some(*c_h_o);
                GateVerdict::Confirming
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use servo_geometry::transform;

    /// The defaults, with the totals of the embedded configuration and no limit on the change
    /// between ticks (its own test below), so each test sees one limit at work.
    fn section() -> SafetySection {
        SafetySection {
            max_total_mm: 200.0,
            max_total_deg: 30.0,
            max_step_change_mm: 1e3,
            max_step_change_deg: 1e3,
            ..SafetySection::default()
        }
    }

    #[test]
    fn the_change_between_ticks_is_limited_both_ways() {
        let s = SafetySection {
            max_total_mm: 200.0,
            max_total_deg: 30.0,
            ..SafetySection::default()
        };
        let mut l = SafetyLimits::new(&s);
        let at = transform([0.3, 0.0, 0.5], [0.0; 3]);
        let full = WorldCorrection {
            translation: Vector3::new(0.002, 0.0, 0.0),
            rotation: Vector3::zeros(),
        };
        // From rest, the 2 mm step comes in 0.5 mm per tick.
        let mut sent = Vec::new();
        for _ in 0..6 {
            let (out, f) = l.limit(&full, &at);
            sent.push((out.translation.x * 1e3, f.change_limited));
        }
        let mm: Vec<f64> = sent.iter().map(|(v, _)| (v * 1e6).round() / 1e6).collect();
        assert_eq!(mm, [0.5, 1.0, 1.5, 2.0, 2.0, 2.0]);
        assert!(sent[0].1 && sent[1].1 && !sent[4].1);
        // And back to zero as gently.
        let (out, f) = l.limit(&WorldCorrection::zero(), &at);
        assert!(f.change_limited && (out.translation.x - 0.0015).abs() < 1e-12);
    }

    #[test]
    fn step_limit_scales_keeping_direction() {
        let mut l = SafetyLimits::new(&section());
        let c = WorldCorrection {
            translation: Vector3::new(0.003, 0.004, 0.0),
            rotation: Vector3::new(0.0, 0.0, 0.005),
        };
        let (out, f) = l.limit(&c, &transform([0.3, 0.0, 0.5], [0.0; 3]));
        assert!(f.step_clipped);
        assert!((out.translation.norm() - 0.002).abs() < 1e-12);
        assert!((out.translation.normalize() - c.translation.normalize()).norm() < 1e-12);
        // Rotation scaled by the same factor as the translation (0.4), under its own limit.
        assert!(
            (out.rotation.norm() - 0.002).abs() < 1e-12,
            "{}",
            out.rotation.norm()
        );
    }

    #[test]
    fn the_tighter_limit_sets_the_common_factor() {
        let mut l = SafetyLimits::new(&section());
        let c = WorldCorrection {
            translation: Vector3::new(0.001, 0.0, 0.0),
            rotation: Vector3::new(0.0, 0.0, 2.0f64.to_radians()),
        };
        let (out, f) = l.limit(&c, &transform([0.3, 0.0, 0.5], [0.0; 3]));
        assert!(f.step_clipped);
        assert!((out.rotation.norm() - 0.5f64.to_radians()).abs() < 1e-12);
        assert!(
            (out.translation.x - 0.00025).abs() < 1e-12,
            "{}",
            out.translation.x
        );
    }

    #[test]
    fn accumulated_limit_holds_per_axis() {
        let mut s = section();
        s.max_total_mm = 5.0;
        let mut l = SafetyLimits::new(&s);
        let w_h_g = transform([0.3, 0.0, 0.5], [0.0; 3]);
        let c = WorldCorrection {
            translation: Vector3::new(0.002, 0.0, 0.0),
            rotation: Vector3::zeros(),
        };
        let mut moved = 0.0;
        for _ in 0..10 {
            moved += l.limit(&c, &w_h_g).0.translation.x;
        }
        assert!((moved - 0.005).abs() < 1e-12, "{moved}");
        // Moving back is allowed.
        let back = WorldCorrection {
            translation: Vector3::new(-0.002, 0.0, 0.0),
            rotation: Vector3::zeros(),
        };
        let (out, f) = l.limit(&back, &w_h_g);
        assert!(!f.total_clipped);
        assert!((out.translation.x + 0.002).abs() < 1e-12);
    }

    #[test]
    fn accumulated_rotation_is_bounded() {
        let mut s = section();
        s.max_total_deg = 2.0;
        let mut l = SafetyLimits::new(&s);
        let w_h_g = transform([0.3, 0.0, 0.5], [0.0; 3]);
        let c = WorldCorrection {
            translation: Vector3::zeros(),
            rotation: Vector3::new(0.0, 0.4f64.to_radians(), 0.0),
        };
        for _ in 0..20 {
            l.limit(&c, &w_h_g);
        }
        assert!(
            l.totals().1.to_degrees() <= 2.0 + 1e-6,
            "{}",
            l.totals().1.to_degrees()
        );
        assert!(l.totals().1.to_degrees() > 1.9);
    }

    #[test]
    fn workspace_box_stops_motion_outwards_only() {
        let mut s = section();
        s.workspace_max_m = [0.301, 0.9, 1.2];
        let mut l = SafetyLimits::new(&s);
        let at = transform([0.3, 0.0, 0.5], [0.0; 3]);
        let out_c = WorldCorrection {
            translation: Vector3::new(0.002, 0.0, 0.0),
            rotation: Vector3::zeros(),
        };
        let (o, f) = l.limit(&out_c, &at);
        assert!(f.workspace_clipped);
        assert!(
            (o.translation.x - 0.001).abs() < 1e-9,
            "{}",
            o.translation.x
        );
        let in_c = WorldCorrection {
            translation: Vector3::new(-0.002, 0.0, 0.0),
            rotation: Vector3::zeros(),
        };
        let (o, f) = l.limit(&in_c, &at);
        assert!(!f.workspace_clipped);
        assert!((o.translation.x + 0.002).abs() < 1e-12);
    }

    #[test]
    fn a_pose_found_outside_the_box_is_brought_back_at_the_step_limit() {
        let mut s = section();
        s.workspace_max_m = [0.301, 0.9, 1.2];
        let mut l = SafetyLimits::new(&s);
        // A reading showed the arm 1 mm past the box's edge, and the margin is 0.5 mm: the law
        // asks for nothing, the layer pulls it back 1.5 mm; from 5 mm out, by the step limit.
        l.set_workspace_margin(0.0005);
        let (o, f) = l.limit(
            &WorldCorrection::zero(),
            &transform([0.302, 0.0, 0.5], [0.0; 3]),
        );
        assert!(f.workspace_clipped);
        assert!((o.translation.x + 0.0015).abs() < 1e-9, "{o:?}");
        let (o, _) = l.limit(
            &WorldCorrection::zero(),
            &transform([0.306, 0.0, 0.5], [0.0; 3]),
        );
        assert!(
            (o.translation.x + s.max_step_mm * 1e-3).abs() < 1e-9,
            "{o:?}"
        );
    }

    #[test]
    fn non_finite_gives_zero() {
        let mut l = SafetyLimits::new(&section());
        let c = WorldCorrection {
            translation: Vector3::new(f64::NAN, 0.0, 0.0),
            rotation: Vector3::zeros(),
        };
        let (o, f) = l.limit(&c, &transform([0.0; 3], [0.0; 3]));
        assert!(f.non_finite);
        assert_eq!(o, WorldCorrection::zero());
    }

    #[test]
    fn gate_confirms_after_a_gap_and_refuses_jumps() {
        let mut g = PoseGate::new(&section());
        let p = transform([0.0, 0.0, 0.6], [0.0; 3]);
        let ms = 1_000_000u64;
        assert_eq!(g.check(&p, 0), GateVerdict::Confirming);
        assert_eq!(g.check(&p, 28 * ms), GateVerdict::Accept);
        assert_eq!(
            g.check(&transform([0.001, 0.0, 0.6], [0.0; 3]), 56 * ms),
            GateVerdict::Accept
        );
        // A jump of 20 cm is refused.
        assert_eq!(
            g.check(&transform([0.2, 0.0, 0.6], [0.0; 3]), 84 * ms),
            GateVerdict::Outlier
        );
        assert_eq!(
            g.check(&transform([0.001, 0.0, 0.6], [0.0; 3]), 112 * ms),
            GateVerdict::Accept
        );
        // After a gap of 2 s: confirmation again.
        let q = transform([0.03, 0.0, 0.6], [0.0; 3]);
        assert_eq!(g.check(&q, 2_112 * ms), GateVerdict::Confirming);
        assert_eq!(g.check(&q, 2_140 * ms), GateVerdict::Accept);
    }
}
