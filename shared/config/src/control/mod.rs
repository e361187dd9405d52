//! The control law of the control process and the pose chain it works on: the desired relative
//! pose, the hand-eye transform it is told, the vision period, and our tracking controller.

use serde::{Deserialize, Serialize};

use crate::{
    Issue, Validate,
    pose::PoseSpec,
    validate::{positive_f64, range_f64, range_i64},
};

/// The controllers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// Proportional, the paper's baseline.
    P,
    /// The paper's pole-placement controller, equation (7).
    PolePlacement,
    /// The paper's Smith predictor, equation (8).
    Smith,
    /// Ours: target-motion estimation with velocity feedforward and delay prediction.
    Tracking,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlSection {
    pub controller: ControllerKind,
    /// Gain of the proportional controller, per vision period (`u = gain / vision_ticks * e` a
    /// tick).
    pub gain: f64,
    /// ViSP's adaptive gain for the proportional controller: when enabled it replaces `gain`
    /// with `lambda(|e|)`, computed at every pose sample (off by default).
    pub adaptive_gain: AdaptiveGainSection,
    /// Closed-loop poles of the pole-placement design, "re+imi" strings.
    pub poles: Vec<String>,
    /// Smith predictor parameters of equation (8).
    pub smith_a: f64,
    pub smith_b: f64,
    pub smith_k: f64,
    /// Vision period in arm ticks (8 in the paper); the controller steps once per vision sample.
    pub vision_ticks: u32,
    /// Desired pose of the object in the camera frame, H_d (C_H_O wanted).
    pub desired: PoseSpec,
    /// The hand-eye transform the controller is told, G_H_C (camera in the gripper frame).
    pub hand_eye: PoseSpec,
    /// Time to ramp the correction down on hold and back up on resume, seconds.
    pub hold_ramp_s: f64,
    /// Coasting through a vision outage (the tracking controller only: the others hold at
    /// once). Once no fresh pose has come for `safety.pose_timeout_s`, control goes on along
    /// the object's estimated motion for at most this long, seconds, then slows to a hold over
    /// `hold_ramp_s`; when poses come back its feedback blends back in over `hold_ramp_s`. The
    /// safety layer bounds every coasting correction as any other. 0: hold at once.
    pub coast_s: f64,
    /// The coast also ends, and control slows to a hold, once the estimated target has moved
    /// this far from where the last pose saw it (counting the slowing down), millimetres.
    pub coast_max_mm: f64,
    /// The same for the target's rotation, degrees.
    pub coast_max_deg: f64,
    /// Our tracking controller (target-motion estimation, feedforward, delay prediction).
    pub tracking: TrackingSection,
    /// Who arms control, letting its corrections reach the arm: `operator` (`servo arm`; the
    /// setting for a real arm) or `automatic` (as ALTER starts; the simulated default). Until
    /// armed, control answers every ALTER request with a zero correction.
    pub arming: Arming,
    /// Allow the scenario's scripted desired-pose steps on a real port (refused otherwise: a
    /// scripted 50 mm step is not what a first run on a real arm should do).
    pub allow_scripted_desired: bool,
}

/// Who arms control.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Arming {
    /// The operator, with `servo arm` (and `servo disarm`).
    Operator,
    /// Armed as ALTER starts; `servo disarm` and `servo arm` still work.
    Automatic,
}

/// Parameters of the tracking controller: a Kalman filter (position, velocity, acceleration) per
/// world coordinate of the object's pose, its motion fed forward, the pose predicted across the loop's delay,
/// and a proportional feedback on what is left.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackingSection {
    /// Standard deviation of a pose sample's translation, metres (measurement noise R).
    pub meas_sigma_m: f64,
    /// Standard deviation of a pose sample's rotation, degrees.
    pub meas_sigma_deg: f64,
    /// The object's jerk as white noise (process noise Q; square root of its spectral density),
    /// m/s^3 per sqrt(Hz): how fast the object may change its acceleration.
    pub jerk_sigma_m_s3: f64,
    /// The same for rotation, deg/s^3 per sqrt(Hz).
    pub jerk_sigma_deg_s3: f64,
    /// The jerk of the smoother estimate control coasts on through a vision outage
    /// (`control.coast_s`), m/s^3 per sqrt(Hz): far below `jerk_sigma_m_s3`, so its velocity and
    /// acceleration average a second or more of samples and can be extrapolated for a second.
    pub coast_jerk_sigma_m_s3: f64,
    /// The same for rotation, deg/s^3 per sqrt(Hz).
    pub coast_jerk_sigma_deg_s3: f64,
    /// An innovation larger than this many standard deviations is a jump: the filter takes the
    /// measured position and keeps its velocity.
    pub jump_sigmas: f64,
    /// Velocity and acceleration estimates within about this many standard deviations of zero
    /// are shrunk towards zero before they are extrapolated (0: never).
    pub shrink_sigmas: f64,
    /// The same for the rotation's estimates: its noise reaches the gripper through the lever of
    /// the desired pose (0.6 m), so it is shrunk harder.
    pub rotation_shrink_sigmas: f64,
    /// Residual errors well below this are corrected gently (the gain scaled by
    /// e^2 / (e^2 + zone^2)): pose noise is not followed tick by tick. Millimetres, translation.
    pub soft_zone_mm: f64,
    /// The same for rotation, degrees.
    pub soft_zone_deg: f64,
    /// Fraction of the remaining error corrected per 28 ms tick (0 < a <= 1). At another
    /// backend's tick (KUKA RSI's 4 or 12 ms) control uses the same rate per second,
    /// `1 - (1 - a)^(tick / 28 ms)` a tick; `pending_ticks` and `lead_s` are likewise derived
    /// from the tick there (servo_control::six_axis::tracking_for_tick).
    pub feedback_per_tick: f64,
    /// ViSP's adaptive gain for the feedback: when enabled it replaces `feedback_per_tick` with
    /// `lambda(|e|)` of the residual, computed every tick (off by default).
    pub adaptive_gain: TrackingAdaptiveGainSection,
    /// Oscillating-motion hypotheses beside the constant-acceleration filter, mixed with it by
    /// how well each explains the samples (an interacting multiple model; see
    /// servo_control::motion_models): one per angular frequency here, rad/s, at most 6. A sine
    /// near one of them, about any centre and on any constant velocity, is extrapolated
    /// across the vision delay without the lag of the constant-acceleration model. Empty: off.
    pub oscillators_rad_s: Vec<f64>,
    /// The oscillators' white acceleration (square root of its spectral density) on their
    /// centre and on their oscillation, m/s^2 per sqrt(Hz): small, as the motion is in their
    /// model.
    pub oscillator_accel_sigma_m_s2: f64,
    /// The same for rotation, deg/s^2 per sqrt(Hz).
    pub oscillator_accel_sigma_deg_s2: f64,
    /// Probability per pose sample that the object's motion changes from one model to another.
    pub model_switch_probability: f64,
    /// The oscillators' predictions are used once poses come at least this far apart, seconds
    /// (they run at every rate). At shorter periods the prediction reaches a few tens of
    /// milliseconds ahead and the constant-acceleration model's error (`A w^3 h^3 / 6`) is
    /// small, while an undamped oscillator excited by the start of a ramp rings for seconds
    /// (measured at one pose per 28 ms tick: 0.6 mm off an exact ramp, against 0.04 mm).
    pub oscillators_from_period_s: f64,
    /// Corrections sent but not yet visible in the robot's reported pose, 28 ms ticks.
    pub pending_ticks: u32,
    /// How long after a tick the corrections sent so far are complete at the arm, seconds: one
    /// tick (the ALTER of a tick lands at the next one; the arm's 8 ms lag ends within it).
    pub lead_s: f64,
}

impl Default for TrackingSection {
    fn default() -> Self {
        Self {
            meas_sigma_m: 0.0003,
            meas_sigma_deg: 0.05,
            jerk_sigma_m_s3: 0.5,
            jerk_sigma_deg_s3: 0.03,
            coast_jerk_sigma_m_s3: 0.01,
            coast_jerk_sigma_deg_s3: 1.0,
            jump_sigmas: 8.0,
            shrink_sigmas: 1.0,
            rotation_shrink_sigmas: 3.0,
            soft_zone_mm: 0.5,
            soft_zone_deg: 0.05,
            feedback_per_tick: 0.6,
            adaptive_gain: TrackingAdaptiveGainSection::default(),
            oscillators_rad_s: vec![1.2, 1.7, 2.4, 3.4],
            oscillator_accel_sigma_m_s2: 0.003,
            oscillator_accel_sigma_deg_s2: 0.5,
            model_switch_probability: 0.02,
            oscillators_from_period_s: 0.1,
            pending_ticks: 1,
            lead_s: 0.028,
        }
    }
}

impl Validate for TrackingSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        positive_f64(
            issues,
            &format!("{key}.meas_sigma_m"),
            self.meas_sigma_m,
            "metres",
        );
        positive_f64(
            issues,
            &format!("{key}.meas_sigma_deg"),
            self.meas_sigma_deg,
            "degrees",
        );
        positive_f64(
            issues,
            &format!("{key}.jerk_sigma_m_s3"),
            self.jerk_sigma_m_s3,
            "m/s^3",
        );
        positive_f64(
            issues,
            &format!("{key}.jerk_sigma_deg_s3"),
            self.jerk_sigma_deg_s3,
            "deg/s^3",
        );
        positive_f64(
            issues,
            &format!("{key}.coast_jerk_sigma_m_s3"),
            self.coast_jerk_sigma_m_s3,
            "m/s^3",
        );
        positive_f64(
            issues,
            &format!("{key}.coast_jerk_sigma_deg_s3"),
            self.coast_jerk_sigma_deg_s3,
            "deg/s^3",
        );
        range_f64(
            issues,
            &format!("{key}.soft_zone_mm"),
            self.soft_zone_mm,
            0.0,
            100.0,
            "mm",
        );
        range_f64(
            issues,
            &format!("{key}.soft_zone_deg"),
            self.soft_zone_deg,
            0.0,
            10.0,
            "degrees",
        );
        range_f64(
            issues,
            &format!("{key}.shrink_sigmas"),
            self.shrink_sigmas,
            0.0,
            100.0,
            "",
        );
        range_f64(
            issues,
            &format!("{key}.jump_sigmas"),
            self.jump_sigmas,
            1.0,
            1e6,
            "",
        );
        range_f64(
            issues,
            &format!("{key}.feedback_per_tick"),
            self.feedback_per_tick,
            1e-6,
            1.0,
            "",
        );
        self.adaptive_gain
            .validate(&format!("{key}.adaptive_gain"), issues);
        if self.oscillators_rad_s.len() > 6 {
            issues.push(Issue::new(
                format!("{key}.oscillators_rad_s"),
                format!("{} frequencies; at most 6", self.oscillators_rad_s.len()),
            ));
        }
        for (i, w) in self.oscillators_rad_s.iter().enumerate() {
            range_f64(
                issues,
                &format!("{key}.oscillators_rad_s[{i}]"),
                *w,
                0.01,
                20.0,
                "rad/s",
            );
        }
        positive_f64(
            issues,
            &format!("{key}.oscillator_accel_sigma_m_s2"),
            self.oscillator_accel_sigma_m_s2,
            "m/s^2",
        );
        positive_f64(
            issues,
            &format!("{key}.oscillator_accel_sigma_deg_s2"),
            self.oscillator_accel_sigma_deg_s2,
            "deg/s^2",
        );
        range_f64(
            issues,
            &format!("{key}.model_switch_probability"),
            self.model_switch_probability,
            1e-6,
            0.5,
            "",
        );
        range_f64(
            issues,
            &format!("{key}.oscillators_from_period_s"),
            self.oscillators_from_period_s,
            0.0,
            10.0,
            "s",
        );
        range_i64(
            issues,
            &format!("{key}.pending_ticks"),
            self.pending_ticks as i64,
            0,
            8,
        );
        range_f64(
            issues,
            &format!("{key}.lead_s"),
            self.lead_s,
            0.0,
            1.0,
            "seconds",
        );
    }
}

/// ViSP's adaptive gain (`vpAdaptiveGain`, `initStandard(at_zero, at_infinity,
/// slope_at_zero)`): a gain that depends on the size of the error,
///
/// `lambda(|e|) = (at_zero - at_infinity) exp(-slope_at_zero |e| / (at_zero - at_infinity)) +
/// at_infinity`,
///
/// `at_zero` at no error, falling towards `at_infinity` as the error grows, with slope
/// `-slope_at_zero` at |e| = 0. |e| is the size of the six-coordinate error in millimetres: the
/// larger of the translation's length and the rotation's arc at the object,
/// `max(|t|, d |theta u|)` with `d` the object's distance from the gripper origin in the
/// desired pose (`|G_H_C H_d|`, 0.65 m by default); `slope_at_zero` is per millimetre.
/// The proportional controller's section ([control.adaptive_gain]): `lambda` replaces `gain`
/// (per vision period, evaluated on each pose sample's error). Pole placement and the Smith
/// predictor take none (their coefficients place the poles they were designed for).
/// The values (used once enabled) are measured for the paper's vision period (N = 8):
/// `at_zero` the fixed gain, so small errors and noise see today's gain, a little less for
/// large ones; at one pose per tick (N = 1) use 0.2, 0.15, 0.002. Measured, it settles as a
/// well-tuned fixed gain does, not faster: docs/CONTROL.md, "ViSP's adaptive gain".
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptiveGainSection {
    /// Use `lambda(|e|)` instead of the fixed gain (false: the fixed gain, as before).
    pub enabled: bool,
    /// The gain at zero error, lambda(0).
    pub at_zero: f64,
    /// The gain the error's growth takes it to, lambda(infinity) (at most `at_zero`).
    pub at_infinity: f64,
    /// The magnitude of lambda's slope at zero error, per millimetre (> 0 unless `at_zero` =
    /// `at_infinity`, a constant gain).
    pub slope_at_zero: f64,
}

impl Default for AdaptiveGainSection {
    fn default() -> Self {
        Self {
            enabled: false,
            at_zero: 0.3,
            at_infinity: 0.25,
            slope_at_zero: 0.002,
        }
    }
}

impl Validate for AdaptiveGainSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        validate_adaptive(
            key,
            [self.at_zero, self.at_infinity, self.slope_at_zero],
            10.0,
            issues,
        );
    }
}

/// The tracking controller's adaptive gain ([control.tracking.adaptive_gain]), as
/// [`AdaptiveGainSection`] but in the units of `feedback_per_tick`: `lambda(|e|)` of the
/// residual (the same size in millimetres) is the fraction of it corrected per 28 ms tick, so
/// `at_zero` and `at_infinity` are at most 1 (at another backend's tick the same rate per
/// second, as `feedback_per_tick`). The values (used once enabled) are measured: `at_zero`
/// today's `feedback_per_tick`, so small residuals (a moving object followed, pose noise) see
/// today's gain, and half of it for large ones (a step), which keeps a large step from
/// overshooting when the loop has a tick more or less delay than `pending_ticks` says, for three
/// ticks more of settling when it has not: docs/CONTROL.md, "ViSP's adaptive gain".
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackingAdaptiveGainSection {
    /// Use `lambda(|e|)` instead of `feedback_per_tick` (false: the fixed gain, as before).
    pub enabled: bool,
    /// The fraction of the residual corrected per tick at zero residual, lambda(0).
    pub at_zero: f64,
    /// The fraction the residual's growth takes it to, lambda(infinity) (at most `at_zero`).
    pub at_infinity: f64,
    /// The magnitude of lambda's slope at zero residual, per millimetre.
    pub slope_at_zero: f64,
}

impl Default for TrackingAdaptiveGainSection {
    fn default() -> Self {
        Self {
            enabled: false,
            at_zero: 0.6,
            at_infinity: 0.3,
            slope_at_zero: 0.03,
        }
    }
}

impl Validate for TrackingAdaptiveGainSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        validate_adaptive(
            key,
            [self.at_zero, self.at_infinity, self.slope_at_zero],
            1.0,
            issues,
        );
    }
}

/// What the two adaptive-gain sections share: their parameters, and switching them.
macro_rules! adaptive_gain_parameters {
    ($($t:ty),*) => {$(
        impl $t {
            /// `[at_zero, at_infinity, slope_at_zero]` if enabled.
            pub fn parameters(&self) -> Option<[f64; 3]> {
                self.enabled
                    .then_some([self.at_zero, self.at_infinity, self.slope_at_zero])
            }

            /// Switches it (`on`; None: as it is) and sets the parameters if given; returns
            /// [`Self::parameters`].
            pub fn switch(&mut self, on: Option<bool>, params: Option<[f64; 3]>) -> Option<[f64; 3]> {
                self.enabled = on.unwrap_or(self.enabled);
                if let Some([z, i, s]) = params {
                    (self.at_zero, self.at_infinity, self.slope_at_zero) = (z, i, s);
                }
                self.parameters()
            }
        }
    )*};
}
adaptive_gain_parameters!(AdaptiveGainSection, TrackingAdaptiveGainSection);

/// `at_zero` in (0, max], `at_infinity` in (0, at_zero], `slope_at_zero` >= 0 and > 0 for a
/// gain that falls (a falling gain with no slope would never leave `at_zero`).
fn validate_adaptive(key: &str, [l0, linf, slope]: [f64; 3], max: f64, issues: &mut Vec<Issue>) {
    range_f64(issues, &format!("{key}.at_zero"), l0, 1e-6, max, "");
    let top = if l0.is_finite() {
        l0.clamp(1e-6, max)
    } else {
        max
    };
    range_f64(
        issues,
        &format!("{key}.at_infinity"),
        linf,
        1e-6,
        top,
        "(at most at_zero)",
    );
    range_f64(
        issues,
        &format!("{key}.slope_at_zero"),
        slope,
        0.0,
        1e6,
        "per mm",
    );
    if slope == 0.0 && l0.is_finite() && linf.is_finite() && l0 > linf {
        issues.push(Issue::new(
            format!("{key}.slope_at_zero"),
            format!(
                "expected a positive slope for a gain that falls from at_zero = {l0} to at_infinity = {linf} (0 only for a constant gain, at_zero = at_infinity)"
            ),
        ));
    }
}

/// Parses a pole written as "re", "re+imi", "re-imi", "imi" (also with `j`, spaces allowed).
pub fn parse_complex(text: &str) -> Result<(f64, f64), String> {
    let s: String = text.chars().filter(|c| !c.is_whitespace()).collect();
    let bad = || format!("expected a complex number such as 0.36+0.15i, got {text:?}");
    if s.is_empty() {
        return Err(bad());
    }
    let Some(body) = s.strip_suffix('i').or_else(|| s.strip_suffix('j')) else {
        return s.parse::<f64>().map(|re| (re, 0.0)).map_err(|_| bad());
    };
    // Split at the last sign that is not the first character nor follows an exponent marker.
    let bytes = body.as_bytes();
    let split = (1..bytes.len())
        .rev()
        .find(|&i| (bytes[i] == b'+' || bytes[i] == b'-') && !matches!(bytes[i - 1], b'e' | b'E'));
    let (re, im) = match split {
        Some(i) => (&body[..i], &body[i..]),
        None => ("0", body),
    };
    let im = match im {
        "" | "+" => "1",
        "-" => "-1",
        other => other,
    };
    let re: f64 = re.parse().map_err(|_| bad())?;
    let im: f64 = im.parse().map_err(|_| bad())?;
    if re.is_finite() && im.is_finite() {
        Ok((re, im))
    } else {
        Err(bad())
    }
}

impl Default for ControlSection {
    fn default() -> Self {
        Self {
            controller: ControllerKind::Tracking,
            gain: 0.3,
            adaptive_gain: AdaptiveGainSection::default(),
            poles: [
                "0.15",
                "0.36+0.15i",
                "0.36-0.15i",
                "0.17+0.175i",
                "0.17-0.175i",
            ]
            .iter()
            .map(|s| s.to_string())
            .collect(),
            smith_a: 7.0,
            smith_b: 1.0,
            smith_k: 0.08,
            vision_ticks: 8,
            desired: PoseSpec::new([0.0, 0.0, 0.6], [0.0, 0.0, 0.0]),
            hand_eye: PoseSpec::new([0.0, 0.0, 0.05], [0.0, 0.0, 0.0]),
            hold_ramp_s: 0.2,
            coast_s: 1.2,
            coast_max_mm: 100.0,
            coast_max_deg: 12.0,
            tracking: TrackingSection::default(),
            arming: Arming::Automatic,
            allow_scripted_desired: false,
        }
    }
}

impl Validate for ControlSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        range_f64(issues, &format!("{key}.gain"), self.gain, 0.0, 10.0, "");
        self.adaptive_gain
            .validate(&format!("{key}.adaptive_gain"), issues);
        // Each adaptive gain belongs to one controller: pole placement and the Smith predictor
        // are designed for their fixed coefficients (a gain that varies moves the poles they
        // place), and each section's values are in the units of the gain it replaces.
        if self.adaptive_gain.enabled && self.controller != ControllerKind::P {
            issues.push(Issue::new(
                format!("{key}.adaptive_gain.enabled"),
                "the adaptive gain of [control.adaptive_gain] is the p controller's (the tracking controller's is [control.tracking.adaptive_gain]; pole placement and the Smith predictor take none)",
            ));
        }
        if self.tracking.adaptive_gain.enabled && self.controller != ControllerKind::Tracking {
            issues.push(Issue::new(
                format!("{key}.tracking.adaptive_gain.enabled"),
                "the adaptive gain of [control.tracking.adaptive_gain] is the tracking controller's (the p controller's is [control.adaptive_gain]; pole placement and the Smith predictor take none)",
            ));
        }
        positive_f64(issues, &format!("{key}.smith_k"), self.smith_k, "");
        range_i64(
            issues,
            &format!("{key}.vision_ticks"),
            self.vision_ticks as i64,
            1,
            1000,
        );
        self.desired.validate(&format!("{key}.desired"), issues);
        self.hand_eye.validate(&format!("{key}.hand_eye"), issues);
        range_f64(
            issues,
            &format!("{key}.hold_ramp_s"),
            self.hold_ramp_s,
            0.0,
            10.0,
            "seconds",
        );
        range_f64(
            issues,
            &format!("{key}.coast_s"),
            self.coast_s,
            0.0,
            10.0,
            "seconds",
        );
        range_f64(
            issues,
            &format!("{key}.coast_max_mm"),
            self.coast_max_mm,
            0.0,
            500.0,
            "mm",
        );
        range_f64(
            issues,
            &format!("{key}.coast_max_deg"),
            self.coast_max_deg,
            0.0,
            90.0,
            "degrees",
        );
        // The Smith predictor's model G0 = (a + b z^-1)/(1 - z^-1) is the loop at the vision
        // period: a = N - 1 ticks land before the next image, b = 1 after it.
        let n = self.vision_ticks as f64;
        if self.controller == ControllerKind::Smith
            && (self.smith_a != n - 1.0 || self.smith_b != 1.0)
        {
            issues.push(Issue::new(
                format!("{key}.smith_a"),
                format!(
                    "the Smith predictor's model must match the vision period: expected smith_a = {} and smith_b = 1 for vision_ticks = {}, got {} and {}",
                    n - 1.0, self.vision_ticks, self.smith_a, self.smith_b
                ),
            ));
        }
        self.tracking.validate(&format!("{key}.tracking"), issues);
        for (i, p) in self.poles.iter().enumerate() {
            match parse_complex(p) {
                Ok((re, im)) if re.hypot(im) >= 1.0 => issues.push(Issue::new(
                    format!("{key}.poles[{i}]"),
                    format!("expected a stable pole (|p| < 1), got {p:?}"),
                )),
                Ok(_) => {}
                Err(e) => issues.push(Issue::new(format!("{key}.poles[{i}]"), e)),
            }
        }
        if self.desired.translation_m[2] <= 0.0 {
            issues.push(Issue::new(
                format!("{key}.desired.translation_m"),
                "expected the object in front of the camera (z > 0)",
            ));
        }
    }
}

#[cfg(test)]
mod control_tests;
