//! What goes on the wire for a correction, in the ALTER profile's terms: the loop decides a
//! world-axes motion of the gripper; the profile says whether the controller takes it in the
//! world or the tool frame (`link.profile.frame`) and as an increment or as the whole
//! correction from the nominal pose (`link.profile.cumulative`). This keeps the controller's
//! commanded set point as the controller composes it, turns each motion into the profile's
//! terms, and turns the counts actually sent (quantised to the profile's units) back into the
//! world motion the controller will make, which is what the loop's model of the arm adds up.
//!
//! Real-time: arithmetic on the stack only; no allocation, no panic.

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use servo_config::link::{AlterFrame, AlterProfile};
use servo_geometry::{Transform, apply_world_motion, world_motion_between};
use servo_link::correction::{Correction, Units};

use crate::WorldCorrection;

/// The controller's side of the corrections.
#[derive(Debug, Clone, Copy)]
pub struct AlterWire {
    frame: AlterFrame,
    cumulative: bool,
    units: Units,
    /// The nominal pose the controller adds corrections to (the set point when ALTER began).
    nominal: Transform,
    /// The set point the controller has been commanded so far.
    commanded: Transform,
    /// The world motion the controller made of the last counts sent.
    last_made: WorldCorrection,
    /// The commanded set point before the last counts sent.
    before_last: Option<Transform>,
}

/// The bounds the counts sent must keep, as the safety layer and the profile set them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepBounds {
    pub max_step_m: f64,
    pub max_step_rad: f64,
    pub max_change_m: f64,
    pub max_change_rad: f64,
}

fn parts(c: &Correction) -> (Vector3<f64>, Vector3<f64>) {
    (
        Vector3::from(c.translation_m),
        Vector3::from(c.rotation_rad),
    )
}

fn correction(t: Vector3<f64>, r: Vector3<f64>) -> Correction {
    Correction {
        translation_m: [t.x, t.y, t.z],
        rotation_rad: [r.x, r.y, r.z],
    }
}

fn pose(t: Vector3<f64>, r: Vector3<f64>) -> Transform {
    Transform::from_parts(Translation3::from(t), UnitQuaternion::from_scaled_axis(r))
}

impl AlterWire {
    /// For a run whose set point starts at `start`.
    pub fn new(profile: &AlterProfile, start: &Transform) -> Self {
        Self {
            frame: profile.frame,
            cumulative: profile.cumulative,
            units: Units::from_profile(profile),
            nominal: *start,
            commanded: *start,
            last_made: WorldCorrection::default(),
            before_last: None,
        }
    }

    /// The correction to send for the world motion `m`, in the profile's frame and mode.
    pub fn encode(&self, m: &WorldCorrection) -> Correction {
        let s = &self.commanded;
        match (self.cumulative, self.frame) {
            (true, AlterFrame::World) => correction(m.translation, m.rotation),
            (true, AlterFrame::Tool) => {
                let r_t = s.rotation.inverse();
                correction(r_t * m.translation, r_t * m.rotation)
            }
            (false, frame) => {
                let next = m.apply(s);
                self.whole(&next, frame)
            }
        }
    }

    /// The whole correction that takes the nominal pose to `target`.
    fn whole(&self, target: &Transform, frame: AlterFrame) -> Correction {
        let n = &self.nominal;
        match frame {
            AlterFrame::World => {
                let w = world_motion_between(n, target);
                correction(w.translation, w.rotation_vector())
            }
            AlterFrame::Tool => {
                let d = n.inverse() * target;
                correction(d.translation.vector, d.rotation.scaled_axis())
            }
        }
    }

    /// The counts sent (as the profile's units give them back), as the world motion the
    /// controller makes of them; the commanded set point moves by it.
    pub fn sent(&mut self, counts: &[i16; 6]) -> WorldCorrection {
        let (made, next) = self.made(counts);
        self.before_last = Some(self.commanded);
        self.commanded = next;
        self.last_made = made;
        made
    }

    /// The controller said the last reply missed its cycle: with the profile's `hold` policy it
    /// applied nothing, so the commanded set point is the one before it.
    pub fn last_missed(&mut self) {
        if let Some(b) = self.before_last.take() {
            self.commanded = b;
        }
    }

    /// The counts for the world motion `m`, rounded so that what the controller makes of them
    /// passes no bound `m` itself kept: the per-tick limits of `b`, and the change from the
    /// last correction sent (the rounding of each component to a count could otherwise take a
    /// correction at a limit past it, and the controller would clip it). A bound `m` already
    /// passes (the workspace box pulling a drifted arm back) is the safety layer's decision
    /// and is left to it. `None` for a correction that is not finite.
    pub fn counts_within(&self, m: &WorldCorrection, b: &StepBounds) -> Option<[i16; 6]> {
        let last = self.last_made;
        let change = |c: &WorldCorrection| {
            (
                (c.translation - last.translation).norm(),
                (c.rotation - last.rotation).norm(),
            )
        };
        // The safety layer measured the change from what it let through, before rounding: a
        // request within two counts of the limit from what was sent kept it.
        let (ct, cr) = change(m);
        let keep_change =
            ct <= b.max_change_m + 2e-5 && cr <= b.max_change_rad + 0.02f64.to_radians();
        let mut m = *m;
        for round in 0..12 {
            // Shrink by what rounding added (more each round, so that it ends).
            let margin = 2e-7 * f64::from(1u32 << round.min(10));
            let counts = self.quantise(&self.encode(&m))?;
            let (made, _) = self.made(&counts);
            let (t, r) = (made.translation.norm(), made.rotation.norm());
            let (dt, dr) = change(&made);
            let step_ok = t <= b.max_step_m + 1e-12 && r <= b.max_step_rad + 1e-12;
            let change_ok =
                !keep_change || (dt <= b.max_change_m + 1e-12 && dr <= b.max_change_rad + 1e-12);
            if step_ok && change_ok {
                return Some(counts);
            }
            // The step towards zero, the change towards the last correction.
            if !step_ok {
                let k = ((b.max_step_m - margin) / t.max(1e-300))
                    .min((b.max_step_rad - margin) / r.max(1e-300))
                    .clamp(0.0, 1.0);
                m = WorldCorrection {
                    translation: m.translation * k,
                    rotation: m.rotation * k,
                };
            } else {
                let k = ((b.max_change_m - margin) / dt.max(1e-300))
                    .min((b.max_change_rad - margin) / dr.max(1e-300))
                    .clamp(0.0, 1.0);
                m = WorldCorrection {
                    translation: last.translation + (m.translation - last.translation) * k,
                    rotation: last.rotation + (m.rotation - last.rotation) * k,
                };
            }
        }
        self.quantise(&self.encode(&m))
    }

    /// The world motion the controller makes of `counts`, and the set point it leads to.
    fn made(&self, counts: &[i16; 6]) -> (WorldCorrection, Transform) {
        let v = self.units.to_mm_deg(counts);
        let c = Correction::from_mm_deg(v);
        let (t, r) = parts(&c);
        let s = self.commanded;
        let next = match (self.cumulative, self.frame) {
            (true, AlterFrame::World) => {
                apply_world_motion(&s, &servo_geometry::WorldMotion::from_vectors(t, r))
            }
            (true, AlterFrame::Tool) => s * pose(t, r),
            (false, AlterFrame::World) => apply_world_motion(
                &self.nominal,
                &servo_geometry::WorldMotion::from_vectors(t, r),
            ),
            (false, AlterFrame::Tool) => self.nominal * pose(t, r),
        };
        let w = world_motion_between(&s, &next);
        (
            WorldCorrection {
                translation: w.translation,
                rotation: w.rotation_vector(),
            },
            next,
        )
    }

    /// The counts for `c`, as the driver will quantise them (for tests and previews).
    pub fn quantise(&self, c: &Correction) -> Option<[i16; 6]> {
        self.units.quantise(c).ok().map(|q| q.counts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use servo_config::link::AlterProfile;

    fn start() -> Transform {
        servo_geometry::transform_deg([0.45, -0.15, 0.43], [0.0, 90.0, 20.0])
    }

    fn motions() -> Vec<WorldCorrection> {
        (0..40)
            .map(|k| {
                let k = k as f64;
                WorldCorrection {
                    translation: Vector3::new(
                        1e-3 * (k * 0.3).sin(),
                        5e-4,
                        -8e-4 * (k * 0.1).cos(),
                    ),
                    rotation: Vector3::new(2e-3 * (k * 0.2).cos(), -1e-3, 3e-3 * (k * 0.05).sin()),
                }
            })
            .collect()
    }

    #[test]
    fn every_frame_and_mode_makes_the_same_motion_of_the_arm() {
        // Whatever the profile, the set point the controller composes from what is sent is the
        // one the world motions make, to the profile's units.
        for (cumulative, frame) in [
            (true, AlterFrame::World),
            (true, AlterFrame::Tool),
            (false, AlterFrame::World),
            (false, AlterFrame::Tool),
        ] {
            let p = AlterProfile {
                cumulative,
                frame,
                ..AlterProfile::default()
            };
            let mut w = AlterWire::new(&p, &start());
            let mut want = start();
            let mut modelled = start();
            for m in motions() {
                want = m.apply(&want);
                let counts = w.quantise(&w.encode(&m)).expect("finite");
                let made = w.sent(&counts);
                modelled = made.apply(&modelled);
                let (dt, dr) = servo_geometry::distance(&want, &modelled);
                // Each tick's rounding, 0.005 mm and 0.005 degree per component at most; the
                // model holds what was sent, so the law sees and corrects what rounding lost.
                assert!(
                    dt < 40e-5 && dr < 0.4f64.to_radians(),
                    "{cumulative} {frame:?}: {dt} m {dr} rad"
                );
            }
            let (dt, _) = servo_geometry::distance(&modelled, &w.commanded);
            assert!(dt < 1e-12);
        }
    }

    #[test]
    fn a_correction_at_the_limit_is_not_rounded_past_it() {
        let p = AlterProfile::default();
        let w = AlterWire::new(&p, &start());
        let (max_m, max_rad) = (0.002, 0.5f64.to_radians());
        // 2 mm whose components both round up to the next count: 1.2055 and 1.5959 mm.
        let x = 1.2055e-3;
        let m = WorldCorrection {
            translation: Vector3::new(x, (max_m * max_m - x * x).sqrt(), 0.0),
            rotation: Vector3::new(0.3, -0.3, 0.3).normalize() * max_rad,
        };
        let plain = w.quantise(&w.encode(&m)).unwrap();
        let b = StepBounds {
            max_step_m: max_m,
            max_step_rad: max_rad,
            max_change_m: 1.0,
            max_change_rad: 1.0,
        };
        let within = w.counts_within(&m, &b).unwrap();
        let (made_plain, _) = w.made(&plain);
        let (made, _) = w.made(&within);
        assert!(
            made_plain.translation.norm() > max_m,
            "the case rounds up: {plain:?}"
        );
        assert!(made.translation.norm() <= max_m && made.rotation.norm() <= max_rad);
        // And not much less: within two counts of it.
        assert!(made.translation.norm() > max_m - 4e-5, "{within:?}");
    }

    #[test]
    fn rounding_never_takes_the_change_past_its_limit() {
        let p = AlterProfile::default();
        let mut w = AlterWire::new(&p, &start());
        let b = StepBounds {
            max_step_m: 0.002,
            max_step_rad: 0.5f64.to_radians(),
            max_change_m: 0.0005,
            max_change_rad: 0.125f64.to_radians(),
        };
        // A ramp at exactly the change limit, along a direction whose components round up.
        let d = Vector3::new(1.2055, (4.0f64 - 1.2055 * 1.2055).sqrt(), 0.0).normalize();
        let mut prev = WorldCorrection::default();
        for k in 1..=4 {
            let m = WorldCorrection {
                translation: d * (0.0005 * f64::from(k)),
                rotation: Vector3::zeros(),
            };
            let counts = w.counts_within(&m, &b).unwrap();
            let made = w.sent(&counts);
            let change = (made.translation - prev.translation).norm();
            assert!(change <= 0.0005 + 1e-12, "tick {k}: {change}");
            prev = made;
        }
    }

    #[test]
    fn a_correction_below_one_count_is_modelled_as_none() {
        let p = AlterProfile::default();
        let mut w = AlterWire::new(&p, &start());
        let m = WorldCorrection {
            translation: Vector3::new(2e-6, 0.0, 0.0),
            rotation: Vector3::zeros(),
        };
        let counts = w.quantise(&w.encode(&m)).unwrap();
        assert_eq!(counts, [0; 6]);
        assert_eq!(w.sent(&counts).translation.norm(), 0.0);
    }
}
