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
        self.commanded = next;
        made
    }

    /// The counts for the world motion `m`, rounded so that what the controller makes of them
    /// is no larger than `max_step_m` / `max_step_rad` (the rounding of each component to a
    /// count can otherwise take a correction at the limit past it, and the controller would
    /// clip it). `None` for a correction that is not finite.
    pub fn counts_within(
        &self,
        m: &WorldCorrection,
        max_step_m: f64,
        max_step_rad: f64,
    ) -> Option<[i16; 6]> {
        let mut m = *m;
        for _ in 0..4 {
            let counts = self.quantise(&self.encode(&m))?;
            let (made, _) = self.made(&counts);
            let (t, r) = (made.translation.norm(), made.rotation.norm());
            if t <= max_step_m + 1e-12 && r <= max_step_rad + 1e-12 {
                return Some(counts);
            }
            // Shrink by what rounding added, and a count more.
            let k = ((max_step_m - 1e-5) / t.max(1e-300))
                .min((max_step_rad - 1e-2f64.to_radians()) / r.max(1e-300))
                .clamp(0.0, 1.0);
            m = WorldCorrection {
                translation: m.translation * k,
                rotation: m.rotation * k,
            };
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
        // 2 mm along a direction whose components all round up.
        let d = Vector3::new(1.0, 1.0, 1.0).normalize();
        let m = WorldCorrection {
            translation: d * max_m,
            rotation: Vector3::new(0.3, -0.3, 0.3).normalize() * max_rad,
        };
        let plain = w.quantise(&w.encode(&m)).unwrap();
        let within = w.counts_within(&m, max_m, max_rad).unwrap();
        let (made_plain, _) = w.made(&plain);
        let (made, _) = w.made(&within);
        assert!(
            made_plain.translation.norm() > max_m,
            "the case rounds up: {plain:?}"
        );
        assert!(made.translation.norm() <= max_m && made.rotation.norm() <= max_rad);
        assert!(made.translation.norm() > max_m - 2e-5, "{within:?}");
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
