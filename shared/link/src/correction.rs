//! The correction the host sends for one tick, and its quantisation to the profile's units.
//!
//! Units: translation dx, dy, dz in metres; rotation rx, ry, rz as an axis-angle vector
//! (angle times unit axis) in radians, in the frame the profile names (world or tool). On the
//! wire they become i16 counts of `translation_unit_mm` and `rotation_unit_deg` (reconstructed:
//! 0.01 mm and 0.01 degree), rounded to nearest and saturated at the i16 range.
//!
//! Runs in the control loop: no allocation, no panic.

use crate::error::LinkError;

/// One tick's correction (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Correction {
    /// dx, dy, dz, metres.
    pub translation_m: [f64; 3],
    /// rx, ry, rz: axis-angle vector, radians.
    pub rotation_rad: [f64; 3],
}

impl Correction {
    pub const ZERO: Self = Self {
        translation_m: [0.0; 3],
        rotation_rad: [0.0; 3],
    };

    /// From millimetres and degrees (the units of `servo link --correction`).
    pub fn from_mm_deg(v: [f64; 6]) -> Self {
        Self {
            translation_m: [v[0] * 1e-3, v[1] * 1e-3, v[2] * 1e-3],
            rotation_rad: [v[3].to_radians(), v[4].to_radians(), v[5].to_radians()],
        }
    }

    /// Millimetres and degrees.
    pub fn to_mm_deg(&self) -> [f64; 6] {
        let t = self.translation_m;
        let r = self.rotation_rad;
        [
            t[0] * 1e3,
            t[1] * 1e3,
            t[2] * 1e3,
            r[0].to_degrees(),
            r[1].to_degrees(),
            r[2].to_degrees(),
        ]
    }
}

/// Wire units of the profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Units {
    pub translation_mm: f64,
    pub rotation_deg: f64,
}

impl Units {
    pub fn from_profile(p: &servo_config::link::AlterProfile) -> Self {
        Self {
            translation_mm: p.translation_unit_mm,
            rotation_deg: p.rotation_unit_deg,
        }
    }

    /// Counts for a correction; `saturated` tells whether any component hit the i16 range.
    pub fn quantise(&self, c: &Correction) -> Result<Quantised, LinkError> {
        let v = c.to_mm_deg();
        let mut counts = [0i16; 6];
        let mut saturated = false;
        for (i, x) in v.iter().enumerate() {
            if !x.is_finite() {
                return Err(LinkError::BadCorrection { axis: i });
            }
            let unit = if i < 3 {
                self.translation_mm
            } else {
                self.rotation_deg
            };
            let q = (x / unit).round();
            if q > i16::MAX as f64 || q < i16::MIN as f64 {
                saturated = true;
            }
            counts[i] = q.clamp(i16::MIN as f64, i16::MAX as f64) as i16;
        }
        Ok(Quantised { counts, saturated })
    }

    /// Millimetres and degrees for counts.
    pub fn to_mm_deg(&self, counts: &[i16; 6]) -> [f64; 6] {
        let mut v = [0.0; 6];
        for i in 0..6 {
            let unit = if i < 3 {
                self.translation_mm
            } else {
                self.rotation_deg
            };
            v[i] = counts[i] as f64 * unit;
        }
        v
    }
}

/// A quantised correction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Quantised {
    pub counts: [i16; 6],
    pub saturated: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantises_to_hundredths() {
        let u = Units {
            translation_mm: 0.01,
            rotation_deg: 0.01,
        };
        let q = u
            .quantise(&Correction::from_mm_deg([
                1.234, -0.005, 400.0, 0.5, -0.126, 0.0,
            ]))
            .unwrap();
        assert_eq!(q.counts, [123, -1, 32767, 50, -13, 0]);
        assert!(q.saturated);
        let c = Correction {
            translation_m: [f64::NAN, 0.0, 0.0],
            rotation_rad: [0.0; 3],
        };
        assert_eq!(u.quantise(&c), Err(LinkError::BadCorrection { axis: 0 }));
    }
}
