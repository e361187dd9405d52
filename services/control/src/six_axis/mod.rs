//! The six-coordinate control core of the paper's section 4.1, the part the real-time loop calls.
//!
//! On each pose sample ([`ControlCore::on_pose`]) the pose error goes through equations (3), (4)
//! and (6) to six world-axes coordinates (translation in metres, axis-angle rotation vector in
//! radians), one controller per coordinate. Every 28 ms tick ([`ControlCore::tick`]) returns the
//! world-axes correction for that tick: for the paper's controllers the latest controller output,
//! an increment per tick repeated on the ticks between two vision samples (the multi-rate
//! structure); for our tracking controller a fresh increment every tick from the predicted
//! object motion.
//!
//! Units: the controllers' input is the pose error itself (not divided by T2) and their output
//! is the increment per tick; that is the loop of the design model `z^-1 G'_robot(z)`, whose
//! gain of 8 per vision period is the 8 repetitions of the increment. The paper's scaling of
//! both by 1/T2 to velocities would cancel in the loop.
//!
//! With `control.adaptive_gain` (or `control.tracking.adaptive_gain`) enabled, the proportional
//! gain (or the tracking feedback) is ViSP's adaptive gain of the error's size,
//! [`crate::adaptive_gain`]; off, the law is the fixed-gain one, bit for bit.
//!
//! Through a vision outage ([`ControlCore::no_fresh_pose`], every tick past the pose timeout) our
//! tracking controller coasts: it goes on along the object's estimated motion for at most
//! `control.coast_s` and while the estimated target stays within `control.coast_max_mm` /
//! `coast_max_deg` of the last pose, then slows to a hold; the paper's controllers, which know no
//! motion, hold at once.
//!
//! Real-time contract: `on_pose`, `tick`, `set_desired`, `hold`, `no_fresh_pose`, `reset` never
//! allocate, block or panic; non-finite inputs are ignored (the sample is refused, the tick
//! returns zero).

use nalgebra::{Vector3, Vector6};
use servo_config::control::{ControlSection, ControllerKind};
use servo_geometry::{
    Transform, WorldMotion, apply_world_motion, pose_error_vector, transform_deg,
    world_motion_between,
};

use crate::{
    ControlError,
    adaptive_gain::{AdaptiveGain, error_size_mm},
    design::{self, Plant, TransferFunction},
    discrete::DiscreteController,
    object_motion::ObjectTracker,
};

/// Largest number of not-yet-visible corrections the core remembers.
pub const MAX_PENDING: usize = 8;

/// One tick's correction, world axes, applied about the gripper's origin:
/// `p' = p + translation`, `R' = exp(rotation) R`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WorldCorrection {
    /// Metres.
    pub translation: Vector3<f64>,
    /// Rotation vector, radians.
    pub rotation: Vector3<f64>,
}

impl WorldCorrection {
    /// No motion.
    pub fn zero() -> Self {
        Self::default()
    }

    /// As a six-vector `[t; w]`.
    pub fn as_vector(&self) -> Vector6<f64> {
        Vector6::new(
            self.translation.x,
            self.translation.y,
            self.translation.z,
            self.rotation.x,
            self.rotation.y,
            self.rotation.z,
        )
    }

    fn from_vector(v: &Vector6<f64>) -> Self {
        Self {
            translation: Vector3::new(v[0], v[1], v[2]),
            rotation: Vector3::new(v[3], v[4], v[5]),
        }
    }

    /// As a world-axes motion (servo-geometry).
    pub fn to_world_motion(&self) -> WorldMotion {
        WorldMotion::from_vectors(self.translation, self.rotation)
    }

    /// The corrected gripper pose.
    pub fn apply(&self, w_h_g: &Transform) -> Transform {
        apply_world_motion(w_h_g, &self.to_world_motion())
    }
}

/// The control law behind the core.
#[derive(Debug, Clone, Copy, PartialEq)]
// Both variants live inline in the core (no heap: the core runs in the real-time loop).
#[allow(clippy::large_enum_variant)]
pub enum Law {
    /// A linear controller of equation (5) per coordinate (proportional, pole placement,
    /// Smith predictor), stepped once per pose sample.
    Linear { axes: [DiscreteController; 6] },
    /// The proportional controller with ViSP's adaptive gain (`control.adaptive_gain`): per
    /// pose sample, `u = lambda(|e|) / vision_ticks * e` on all six coordinates, |e| the
    /// error's size in millimetres ([`error_size_mm`]).
    AdaptiveProportional {
        gain: AdaptiveGain,
        vision_ticks: f64,
    },
    /// Ours: object-motion estimation, velocity feedforward, delay prediction, feedback.
    Tracking(TrackingLaw),
}

/// The parameters and state of our tracking controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingLaw {
    pub tracker: ObjectTracker,
    /// Fraction of the residual corrected per tick.
    pub feedback_per_tick: f64,
    /// ViSP's adaptive gain in its place (`control.tracking.adaptive_gain`), per 28 ms tick,
    /// evaluated on the residual's size in millimetres ([`error_size_mm`]); None: the fixed
    /// `feedback_per_tick`.
    pub adaptive: Option<AdaptiveGain>,
    /// The tick over the 28 ms the adaptive gain is stated for (1 at the VAL II's tick): at
    /// another tick `lambda` becomes `1 - (1 - lambda)^ratio`, the same rate per second.
    pub tick_ratio: f64,
    /// Corrections sent that the robot's reported pose does not show yet.
    pub pending_ticks: usize,
    /// How long after a tick the corrections already sent are complete, seconds.
    pub lead_s: f64,
    /// Residuals well below this (per coordinate: metres for translation, radians for
    /// rotation) are corrected gently: the gain is scaled by `e^2 / (e^2 + zone^2)`, so pose
    /// noise is not followed tick by tick while a real error is corrected at full gain.
    pub soft_zone: [f64; 2],
}

impl TrackingLaw {
    /// From the configuration's `tracking` section (its per-tick values for the 28 ms tick;
    /// [`TrackingLaw::at_tick`] for another).
    pub fn from_config(t: &servo_config::control::TrackingSection) -> Result<Self, ControlError> {
        Ok(Self {
            tracker: ObjectTracker::new(
                t.meas_sigma_m,
                t.meas_sigma_deg.to_radians(),
                t.jerk_sigma_m_s3,
                t.jerk_sigma_deg_s3.to_radians(),
                t.jump_sigmas,
            )
            .with_shrink_sigmas(t.shrink_sigmas, t.rotation_shrink_sigmas)
            .with_coast_jerk_sigmas(
                t.coast_jerk_sigma_m_s3,
                t.coast_jerk_sigma_deg_s3.to_radians(),
            )
            .with_motion_models(
                &t.oscillators_rad_s,
                t.oscillator_accel_sigma_m_s2,
                t.oscillator_accel_sigma_deg_s2.to_radians(),
                t.model_switch_probability,
                t.oscillators_from_period_s,
            ),
            feedback_per_tick: t.feedback_per_tick,
            adaptive: AdaptiveGain::from_parameters(t.adaptive_gain.parameters())?,
            tick_ratio: 1.0,
            pending_ticks: (t.pending_ticks as usize).min(MAX_PENDING),
            lead_s: t.lead_s,
            soft_zone: [t.soft_zone_mm * 1e-3, t.soft_zone_deg.to_radians()],
        })
    }

    /// The law at a tick of `tick_s`: the adaptive gain's values, stated per 28 ms tick, are
    /// converted to the same rate per second (as [`tracking_for_tick`] converts
    /// `feedback_per_tick`).
    pub fn at_tick(mut self, tick_s: f64) -> Self {
        self.tick_ratio = if (tick_s - TRACKING_STATED_TICK_S).abs() < 1e-9 {
            1.0
        } else {
            tick_s / TRACKING_STATED_TICK_S
        };
        self
    }

    /// The fraction of the residual `fb` corrected this tick (`lever_m`: see
    /// [`error_size_mm`]).
    #[inline]
    fn feedback(&self, fb: &Vector6<f64>, lever_m: f64) -> f64 {
        match &self.adaptive {
            None => self.feedback_per_tick,
            Some(g) => {
                let l = g.value(error_size_mm(fb, lever_m)).min(1.0);
                if self.tick_ratio == 1.0 {
                    l
                } else {
                    1.0 - (1.0 - l).max(0.0).powf(self.tick_ratio)
                }
            }
        }
    }
}

/// What the core is doing, for logs and tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoreStatus {
    /// In hold (no fresh poses): the correction ramps to zero.
    pub holding: bool,
    /// Coasting (no fresh poses): the correction follows the estimated target motion.
    pub coasting: bool,
    /// The factor on the correction, 0 (held) to 1 (running).
    pub ramp: f64,
    /// Pose samples accepted since the last reset.
    pub poses: u64,
    /// Samples refused (non-finite).
    pub refused: u64,
}

/// The control core: pose samples in, one correction per tick out.
#[derive(Debug, Clone)]
pub struct ControlCore {
    law: Law,
    law_at_reset: Law,
    tick_s: f64,
    h_d: Transform,
    /// The object's distance from the gripper origin at the desired pose, `|G_H_C H_d|`,
    /// metres: the lever that makes a rotation error a length for the adaptive gain.
    lever_m: f64,
    g_h_c: Transform,
    c_h_g: Transform,
    /// Latest output of the linear law, per tick.
    u: Vector6<f64>,
    pending: [Vector6<f64>; MAX_PENDING],
    pending_next: usize,
    holding: bool,
    ramp: f64,
    ramp_step: f64,
    hold_ramp_s: f64,
    poses: u64,
    refused: u64,
    coast: CoastLimits,
    /// Coasting since `coast_from_s` (the first tick past the pose timeout).
    coasting: bool,
    coast_from_s: f64,
    /// Pose age (now less the estimate's time) from which the target is predicted from the
    /// coasting estimate instead, seconds: [`STALE_AFTER_S`] past the normal age of two vision
    /// periods.
    stale_from_s: f64,
    /// The share of the coasting estimate in the predicted target, 0 to 1.
    coast_blend: f64,
    /// The share of the feedback, 0 to 1 (smoothstep): it blends back in over `hold_ramp_s`
    /// after a coast that a pose ended, so the correction to the re-measured target does not
    /// jump.
    rejoin: f64,
}

/// A pose this much older than two vision periods is stale: the target is predicted from the
/// tracker's smoother coasting estimate ([`ObjectTracker::predict_coast`]) from then on, blended
/// in over [`STALE_BLEND_S`] (and back out over `hold_ramp_s` once poses come again).
pub const STALE_AFTER_S: f64 = 0.08;
/// See [`STALE_AFTER_S`], seconds.
pub const STALE_BLEND_S: f64 = 0.15;

/// How far a coast may go: `control.coast_s`, `coast_max_mm`, `coast_max_deg`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoastLimits {
    /// Seconds from the first tick past the pose timeout (0: no coasting).
    pub max_s: f64,
    /// The estimated target's translation (m) and rotation (rad) from where the last pose saw
    /// it, the slowing down to a hold included.
    pub max_m: f64,
    pub max_rad: f64,
}

impl CoastLimits {
    /// From the configuration's `control` section.
    pub fn from_config(cfg: &ControlSection) -> Self {
        Self {
            max_s: cfg.coast_s.max(0.0),
            max_m: cfg.coast_max_mm * 1e-3,
            max_rad: cfg.coast_max_deg.to_radians(),
        }
    }
}

/// A sample gap the tracker keeps its estimate across, seconds, when coasting may last
/// `coast_s` past the pose timeout: 1 s and the coast (a pose timeout up to 1 s is covered).
pub fn restart_gap_s(coast_s: f64) -> f64 {
    1.0 + coast_s.max(0.0)
}

/// Builds the law a configuration names, designed for its vision period.
pub fn law_from_config(cfg: &ControlSection) -> Result<Law, ControlError> {
    let tf = match cfg.controller {
        ControllerKind::Tracking => {
            return Ok(Law::Tracking(TrackingLaw::from_config(&cfg.tracking)?));
        }
        ControllerKind::P => match AdaptiveGain::from_parameters(cfg.adaptive_gain.parameters())? {
            Some(gain) => {
                return Ok(Law::AdaptiveProportional {
                    gain,
                    vision_ticks: cfg.vision_ticks.max(1) as f64,
                });
            }
            None => proportional_for(cfg.gain, cfg.vision_ticks),
        },
        ControllerKind::PolePlacement => {
            let poles = design::parse_poles(&cfg.poles)?;
            design::pole_placement(&Plant::paper(cfg.vision_ticks), &poles)?.controller
        }
        ControllerKind::Smith => design::smith(cfg.smith_a, cfg.smith_b, cfg.smith_k)?,
    };
    linear_law(&tf)
}

/// The proportional controller for a gain given per vision period: the increment per tick is
/// `gain / vision_ticks` of the error, so that `gain` of the error is commanded per period.
pub fn proportional_for(gain: f64, vision_ticks: u32) -> TransferFunction {
    design::proportional(gain / vision_ticks.max(1) as f64)
}

/// The same transfer function on all six coordinates.
pub fn linear_law(tf: &TransferFunction) -> Result<Law, ControlError> {
    let c = DiscreteController::new(tf)?;
    Ok(Law::Linear { axes: [c; 6] })
}

/// The tick `control.tracking`'s per-tick parameters are stated for: the VAL II's 28 ms.
pub const TRACKING_STATED_TICK_S: f64 = 0.028;

/// The arm's lag behind its set point, `tau1 + tau2` of `G_arm(s)`, seconds.
pub const ARM_LAG_S: f64 = 0.008;

/// `control.tracking` for a tick of `tick_s`, from parameters stated per 28 ms tick: the same
/// feedback per second (`1 - (1 - a)^(tick / 28 ms)` per tick), the corrections still hidden
/// by the arm's lag (`ceil(8 ms / tick)` ticks), and a lead of one tick and the lag (the
/// correction of a tick lands at the next one and the arm follows 8 ms behind it; at 28 ms the
/// lag ends within the tick). At 28 ms the section itself, unchanged.
pub fn tracking_for_tick(
    t: &servo_config::control::TrackingSection,
    tick_s: f64,
) -> servo_config::control::TrackingSection {
    if (tick_s - TRACKING_STATED_TICK_S).abs() < 1e-9 {
        return t.clone();
    }
    let r = tick_s / TRACKING_STATED_TICK_S;
    servo_config::control::TrackingSection {
        feedback_per_tick: 1.0 - (1.0 - t.feedback_per_tick).max(0.0).powf(r),
        pending_ticks: ((ARM_LAG_S / tick_s).ceil() as u32).max(1),
        lead_s: tick_s + ARM_LAG_S,
        ..t.clone()
    }
}

impl ControlCore {
    /// The core of a configuration, for a tick period `tick_s` (0.028 s for the VAL II; the
    /// tracking law's per-tick parameters are converted for other ticks, [`tracking_for_tick`]).
    pub fn new(cfg: &ControlSection, tick_s: f64) -> Result<Self, ControlError> {
        let law = match cfg.controller {
            ControllerKind::Tracking => Law::Tracking(
                TrackingLaw::from_config(&tracking_for_tick(&cfg.tracking, tick_s))?
                    .at_tick(tick_s),
            ),
            _ => law_from_config(cfg)?,
        };
        Self::with_law(cfg, tick_s, law)
    }

    /// The core with a given law (the desired pose, hand-eye transform, hold ramp and coasting
    /// from `cfg`).
    pub fn with_law(cfg: &ControlSection, tick_s: f64, law: Law) -> Result<Self, ControlError> {
        let mut law = law;
        if let Law::Tracking(t) = &mut law {
            t.tracker = t.tracker.with_restart_gap_s(restart_gap_s(cfg.coast_s));
        }
        if !(tick_s.is_finite() && tick_s > 0.0) {
            return Err(ControlError::OutOfRange {
                what: "tick_s",
                value: tick_s,
                expected: "a positive number of seconds",
            });
        }
        let pose =
            |p: &servo_config::pose::PoseSpec| transform_deg(p.translation_m, p.rotation_deg);
        let g_h_c = pose(&cfg.hand_eye);
        let h_d = pose(&cfg.desired);
        let ramp_step = if cfg.hold_ramp_s > 0.0 {
            (tick_s / cfg.hold_ramp_s).min(1.0)
        } else {
            1.0
        };
        Ok(Self {
            law,
            law_at_reset: law,
            tick_s,
            h_d,
            lever_m: lever(&g_h_c, &h_d),
            g_h_c,
            c_h_g: g_h_c.inverse(),
            u: Vector6::zeros(),
            pending: [Vector6::zeros(); MAX_PENDING],
            pending_next: 0,
            holding: false,
            ramp: 1.0,
            ramp_step,
            hold_ramp_s: cfg.hold_ramp_s.max(0.0),
            poses: 0,
            refused: 0,
            coast: CoastLimits::from_config(cfg),
            coasting: false,
            coast_from_s: 0.0,
            stale_from_s: STALE_AFTER_S + 2.0 * f64::from(cfg.vision_ticks.max(1)) * tick_s,
            coast_blend: 0.0,
            rejoin: 1.0,
        })
    }

    /// The tick period, seconds.
    pub fn tick_s(&self) -> f64 {
        self.tick_s
    }

    /// The desired pose `H_d` (a `C_H_O`).
    pub fn desired(&self) -> &Transform {
        &self.h_d
    }

    /// The hand-eye transform the core is told, `G_H_C`.
    pub fn hand_eye(&self) -> Transform {
        self.g_h_c
    }

    /// The law and its state.
    pub fn law(&self) -> &Law {
        &self.law
    }

    /// Status for logs.
    pub fn status(&self) -> CoreStatus {
        CoreStatus {
            holding: self.holding,
            coasting: self.coasting,
            ramp: self.ramp,
            poses: self.poses,
            refused: self.refused,
        }
    }

    /// A new pose sample: the object in the camera frame `c_h_o`, the gripper's world pose
    /// when the image was captured, the capture time and the current time (seconds, one clock).
    /// Ends a hold (the correction ramps back up) or a coast (the feedback blends back in).
    /// Returns false if the sample was refused.
    pub fn on_pose(
        &mut self,
        c_h_o: &Transform,
        w_h_g_at_capture: &Transform,
        capture_time_s: f64,
        now_s: f64,
    ) -> bool {
        if !(finite_pose(c_h_o)
            && finite_pose(w_h_g_at_capture)
            && capture_time_s.is_finite()
            && now_s.is_finite())
        {
            self.refused += 1;
            return false;
        }
        self.poses += 1;
        self.holding = false;
        if self.coasting {
            self.coasting = false;
            self.rejoin = 0.0;
        }
        match &mut self.law {
            Law::Linear { axes } => {
                let x = pose_error_vector(
                    c_h_o,
                    &self.h_d,
                    &self.g_h_c,
                    &w_h_g_at_capture.rotation,
                    1.0,
                );
                for i in 0..6 {
                    self.u[i] = axes[i].step(x[i]);
                }
            }
            Law::AdaptiveProportional { gain, vision_ticks } => {
                let x = pose_error_vector(
                    c_h_o,
                    &self.h_d,
                    &self.g_h_c,
                    &w_h_g_at_capture.rotation,
                    1.0,
                );
                let k = gain.value(error_size_mm(&x, self.lever_m)) / *vision_ticks;
                self.u = x * k;
            }
            Law::Tracking(t) => {
                let w_h_o = w_h_g_at_capture * self.g_h_c * c_h_o;
                t.tracker.update(&w_h_o, capture_time_s);
            }
        }
        true
    }

    /// One tick: the correction to send now, given the gripper's reported world pose.
    pub fn tick(&mut self, now_s: f64, w_h_g_now: &Transform) -> WorldCorrection {
        self.update_coast_blend(now_s);
        let raw = if now_s.is_finite() && finite_pose(w_h_g_now) {
            self.raw_tick(now_s, w_h_g_now)
        } else {
            Vector6::zeros()
        };
        if self.holding {
            self.ramp = (self.ramp - self.ramp_step).max(0.0);
        } else {
            self.ramp = (self.ramp + self.ramp_step).min(1.0);
        }
        self.rejoin = (self.rejoin + self.ramp_step).min(1.0);
        // Smoothstep of the ramp: the correction starts and ends its change gently.
        let r = self.ramp;
        let mut out = raw * (r * r * (3.0 - 2.0 * r));
        if out.iter().any(|v| !v.is_finite()) {
            out = Vector6::zeros();
        }
        self.pending[self.pending_next] = out;
        self.pending_next = (self.pending_next + 1) % MAX_PENDING;
        WorldCorrection::from_vector(&out)
    }

    /// The share of the coasting estimate: up with the pose's age past `stale_from_s`
    /// (smoothstep over [`STALE_BLEND_S`]), down over `hold_ramp_s` once a pose has come.
    fn update_coast_blend(&mut self, now_s: f64) {
        let Law::Tracking(t) = &self.law else {
            return;
        };
        if !(t.tracker.is_initialised() && now_s.is_finite()) {
            self.coast_blend = 0.0;
            return;
        }
        let x = ((now_s - t.tracker.time_s() - self.stale_from_s) / STALE_BLEND_S).clamp(0.0, 1.0);
        let want = x * x * (3.0 - 2.0 * x);
        self.coast_blend = if want >= self.coast_blend {
            want
        } else {
            (self.coast_blend - self.ramp_step).max(want)
        };
    }

    /// The gripper pose that puts the camera at the desired pose on the object predicted at
    /// `time`: from the tracker's estimate, blended with its coasting estimate by
    /// `coast_blend`.
    fn target(&self, t: &TrackingLaw, time: f64) -> Transform {
        let w = self.coast_blend;
        let p = t.tracker.predict(time);
        let o = if w > 0.0 {
            blend_pose(&p, &t.tracker.predict_coast(time), w)
        } else {
            p
        };
        o * self.h_d.inverse() * self.c_h_g
    }

    fn raw_tick(&mut self, now_s: f64, w_h_g_now: &Transform) -> Vector6<f64> {
        match &self.law {
            Law::Linear { .. } | Law::AdaptiveProportional { .. } => self.u,
            Law::Tracking(t) => {
                if !t.tracker.is_initialised() {
                    return Vector6::zeros();
                }
                // Where the gripper will be once the corrections already sent have landed.
                let mut c = *w_h_g_now;
                for k in 0..t.pending_ticks {
                    let idx = (self.pending_next + MAX_PENDING - t.pending_ticks + k) % MAX_PENDING;
                    c = WorldCorrection::from_vector(&self.pending[idx]).apply(&c);
                }
                let g1 = self.target(t, now_s + t.lead_s);
                let g2 = self.target(t, now_s + self.tick_s + t.lead_s);
                let ff = motion_vector(&world_motion_between(&g1, &g2));
                let fb = motion_vector(&world_motion_between(&c, &g1));
                let j = self.rejoin;
                let share = j * j * (3.0 - 2.0 * j);
                let alpha = t.feedback(&fb, self.lever_m);
                let mut out = ff;
                for i in 0..6 {
                    let z = t.soft_zone[i / 3];
                    let e = fb[i];
                    let soft = if z > 0.0 {
                        e * e / (e * e + z * z)
                    } else {
                        1.0
                    };
                    out[i] += e * alpha * soft * share;
                }
                out
            }
        }
    }

    /// A new desired pose `H_d`; may step during a run.
    pub fn set_desired(&mut self, h_d: &Transform) {
        if finite_pose(h_d) {
            self.h_d = *h_d;
            self.lever_m = lever(&self.g_h_c, h_d);
        }
    }

    /// No fresh poses: stop feeding, ramp the correction down to zero over `hold_ramp_s`.
    /// The next accepted pose ends the hold and the correction ramps back up.
    pub fn hold(&mut self) {
        self.holding = true;
        self.coasting = false;
    }

    /// No fresh pose within the pose timeout at `now_s` (called every such tick): coast along
    /// the estimated target motion while `control.coast_s` and the distances allow (returns
    /// true), then hold ([`ControlCore::hold`]: the correction slows to zero over
    /// `hold_ramp_s`) until the next pose (returns false). The paper's controllers, and ours
    /// before its first pose, hold at once; a hold once begun is not left for a coast.
    pub fn no_fresh_pose(&mut self, now_s: f64) -> bool {
        if self.holding {
            return false;
        }
        let can_coast = self.coast.max_s > 0.0
            && now_s.is_finite()
            && matches!(&self.law, Law::Tracking(t) if t.tracker.is_initialised());
        if can_coast && !self.coasting {
            self.coasting = true;
            self.coast_from_s = now_s;
        }
        if can_coast && now_s - self.coast_from_s <= self.coast.max_s && self.coast_in_reach(now_s)
        {
            return true;
        }
        self.hold();
        false
    }

    /// The estimated target, predicted to where a hold begun now would end (the next tick's
    /// target and half the hold ramp: the smoothstep's distance at the coasting speed), is
    /// within the coast's distances of where the last pose saw it.
    fn coast_in_reach(&self, now_s: f64) -> bool {
        let Law::Tracking(t) = &self.law else {
            return false;
        };
        let seen = self.target(t, t.tracker.time_s());
        let ahead = self.target(t, now_s + self.tick_s + t.lead_s + 0.5 * self.hold_ramp_s);
        let (dt, dr) = servo_geometry::distance(&seen, &ahead);
        dt.is_finite() && dr.is_finite() && dt <= self.coast.max_m && dr <= self.coast.max_rad
    }

    /// Back to the state after construction (controllers' memory, estimates, pending
    /// corrections cleared); the desired pose is kept.
    pub fn reset(&mut self) {
        self.law = self.law_at_reset;
        if let Law::Tracking(t) = &mut self.law {
            t.tracker.reset();
        }
        self.u = Vector6::zeros();
        self.pending = [Vector6::zeros(); MAX_PENDING];
        self.pending_next = 0;
        self.holding = false;
        self.ramp = 1.0;
        self.poses = 0;
        self.refused = 0;
        self.coasting = false;
        self.coast_blend = 0.0;
        self.rejoin = 1.0;
    }
}

/// `a` moved the share `w` of the way to `b`: translation on the line, rotation about the
/// rotation between them.
fn blend_pose(a: &Transform, b: &Transform, w: f64) -> Transform {
    let t = a.translation.vector + (b.translation.vector - a.translation.vector) * w;
    let d = servo_geometry::to_vector(&(b.rotation * a.rotation.inverse()));
    Transform::from_parts(t.into(), servo_geometry::from_vector(&(d * w)) * a.rotation)
}

fn motion_vector(m: &WorldMotion) -> Vector6<f64> {
    let w = m.rotation_vector();
    Vector6::new(
        m.translation.x,
        m.translation.y,
        m.translation.z,
        w.x,
        w.y,
        w.z,
    )
}

/// The object's distance from the gripper origin at the desired pose, `|G_H_C H_d|`, metres.
fn lever(g_h_c: &Transform, h_d: &Transform) -> f64 {
    (g_h_c * h_d).translation.vector.norm()
}

fn finite_pose(h: &Transform) -> bool {
    h.translation.vector.iter().all(|v| v.is_finite())
        && h.rotation.coords.iter().all(|v| v.is_finite())
}

#[cfg(test)]
mod tests;
