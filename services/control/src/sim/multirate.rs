//! The multi-rate six-coordinate simulation: the arm at the 28 ms tick, the camera every N
//! ticks, the pose arriving after the vision delay, pose noise, and the error sources the paper
//! names (intrinsics and hand-eye transform known only approximately). It drives the same
//! [`ControlCore`] the real-time loop uses.
//!
//! One tick j (time j T1): capture an image if j is a multiple of N (the true relative pose
//! from the arm's actual pose, through the intrinsics error model, plus noise; it arrives
//! `vision_delay_ticks` later); deliver the poses that have arrived to `on_pose`; record the
//! true error; ask `tick` for the correction (given the arm's actual pose); the correction
//! reaches the arm's set-point `alter_delay_ticks` later (one tick: the ALTER of this tick is
//! used in the next interval); during the interval each Cartesian coordinate of the arm follows
//! its set-point through `G_arm(s) = 1/((1 + 0.003 s)(1 + 0.005 s))`, integrated in sub-steps
//! (or exactly at the end of the interval for the ideal arm of the design model).
//!
//! Intrinsics error model (first order, planar target at depth Z): with the true focal length
//! `f (1 + focal_error)` the estimated depth is `Z / (1 + focal_error)`; a principal point off by
//! (dx, dy) px rotates the estimate about the camera centre by (-dy/f, dx/f, 0) rad.

use std::collections::VecDeque;

use nalgebra::Vector6;
use rand::{SeedableRng, rngs::StdRng};
use rand_distr::{Distribution, Normal};
use servo_geometry::{
    Transform, apply_world_motion, from_vector, transform, transform_deg, world_motion_between,
};

use crate::{ControlError, six_axis::ControlCore, six_axis::WorldCorrection};

/// The arm's dynamics per Cartesian coordinate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ArmModel {
    /// The set-point is reached by the end of the interval (the design model's assumption).
    Ideal,
    /// `1/((1 + tau1 s)(1 + tau2 s))`, integrated in `substeps` per tick.
    Lag {
        tau1_s: f64,
        tau2_s: f64,
        substeps: u32,
    },
}

impl ArmModel {
    /// The paper's arm, tau1 = 3 ms, tau2 = 5 ms.
    pub fn paper() -> Self {
        Self::Lag {
            tau1_s: 0.003,
            tau2_s: 0.005,
            substeps: 56,
        }
    }
}

/// The simulated system.
#[derive(Debug, Clone, PartialEq)]
pub struct MultiRateModel {
    pub tick_s: f64,
    pub vision_ticks: u32,
    pub vision_delay_ticks: u32,
    pub alter_delay_ticks: u32,
    pub arm: ArmModel,
    /// Pose noise, standard deviation per camera axis: translation (m) and rotation (rad).
    pub noise_m: [f64; 3],
    pub noise_rad: [f64; 3],
    /// Intrinsics error: relative focal error, principal point error (px), focal length (px).
    pub focal_error: f64,
    pub principal_point_error_px: [f64; 2],
    pub focal_px: f64,
    /// The true hand-eye transform is the one the controller is told times this.
    pub hand_eye_error: Transform,
    /// Initial gripper pose.
    pub w_h_g0: Transform,
    /// Time simulated at rest before the scenario starts (filters settle), seconds.
    pub preroll_s: f64,
    pub seed: u64,
}

impl MultiRateModel {
    /// The paper's system at a vision period of `vision_ticks`, delay one vision period, with
    /// pose noise (0.1, 0.1, 0.3) mm and 0.05 degrees, and the error sources of the embedded
    /// configuration's synthetic camera.
    pub fn paper(vision_ticks: u32) -> Self {
        let n = vision_ticks.max(1);
        let camera = servo_config::SystemConfig::embedded().camera;
        let cam = camera.synthetic;
        Self {
            tick_s: 0.028,
            vision_ticks: n,
            vision_delay_ticks: n,
            alter_delay_ticks: 1,
            arm: ArmModel::paper(),
            noise_m: [1e-4, 1e-4, 3e-4],
            noise_rad: [0.05f64.to_radians(); 3],
            focal_error: cam.focal_error,
            principal_point_error_px: cam.principal_point_error_px,
            focal_px: camera.intrinsics.fx,
            hand_eye_error: transform_deg(
                cam.hand_eye_error.translation_m,
                cam.hand_eye_error.rotation_deg,
            ),
            w_h_g0: transform([0.45, 0.1, 0.55], [std::f64::consts::PI, 0.0, 0.0]),
            preroll_s: 3.0,
            seed: 1,
        }
    }

    /// The design model's assumptions on the same structure: ideal arm, no noise, exact
    /// intrinsics and hand-eye transform.
    pub fn ideal(vision_ticks: u32) -> Self {
        Self {
            arm: ArmModel::Ideal,
            noise_m: [0.0; 3],
            noise_rad: [0.0; 3],
            focal_error: 0.0,
            principal_point_error_px: [0.0; 2],
            hand_eye_error: Transform::identity(),
            ..Self::paper(vision_ticks)
        }
    }

    /// Without noise.
    pub fn without_noise(mut self) -> Self {
        self.noise_m = [0.0; 3];
        self.noise_rad = [0.0; 3];
        self
    }

    /// Without intrinsics and hand-eye errors.
    pub fn without_model_errors(mut self) -> Self {
        self.focal_error = 0.0;
        self.principal_point_error_px = [0.0; 2];
        self.hand_eye_error = Transform::identity();
        self
    }

    fn check(&self) -> Result<(), ControlError> {
        let bad = |what, reason: &str| {
            Err(ControlError::BadSimulation {
                what,
                reason: reason.to_string(),
            })
        };
        if !(self.tick_s.is_finite() && self.tick_s > 0.0) {
            return bad("tick_s", "must be a positive number of seconds");
        }
        if self.vision_ticks == 0 {
            return bad("vision_ticks", "must be at least 1");
        }
        if self.alter_delay_ticks == 0 {
            return bad("alter_delay_ticks", "must be at least 1");
        }
        if self
            .noise_m
            .iter()
            .chain(&self.noise_rad)
            .any(|s| !(s.is_finite() && *s >= 0.0))
        {
            return bad("noise", "standard deviations must be finite and >= 0");
        }
        if let ArmModel::Lag {
            tau1_s,
            tau2_s,
            substeps,
        } = self.arm
            && (!(tau1_s > 0.0 && tau2_s > 0.0) || substeps == 0)
        {
            return bad("arm", "time constants must be > 0 and substeps >= 1");
        }
        Ok(())
    }
}

/// The record of a run, one sample per tick from t = 0.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trace {
    pub t: Vec<f64>,
    /// True error, world axes: the motion from the gripper's actual pose to where it should be
    /// (`W_H_O H_d^-1 C_H_G` with the true hand-eye transform); metres and radians.
    pub error: Vec<Vector6<f64>>,
    /// The correction sent at each tick.
    pub correction: Vec<Vector6<f64>>,
}

struct InFlight {
    arrival_tick: i64,
    c_h_o: Transform,
    w_h_g: Transform,
    capture_s: f64,
}

/// Runs the core on the model while the object follows `object(t)` (t < 0: at rest), for
/// `duration_s`, after the pre-roll. The desired pose is the core's. The gripper starts at
/// `model.w_h_g0`; use [`start_object`] for an object seen there at the desired pose.
pub fn simulate(
    model: &MultiRateModel,
    core: &mut ControlCore,
    object: &dyn Fn(f64) -> Transform,
    duration_s: f64,
) -> Result<Trace, ControlError> {
    model.check()?;
    if !(duration_s.is_finite() && duration_s > 0.0 && duration_s / model.tick_s < 1e7) {
        return Err(ControlError::BadSimulation {
            what: "duration",
            reason: format!("{duration_s} s is not a usable duration"),
        });
    }
    let mut rng = StdRng::seed_from_u64(model.seed);
    let normal = Normal::new(0.0, 1.0).map_err(|e| ControlError::BadSimulation {
        what: "noise",
        reason: e.to_string(),
    })?;
    let h_d = *core.desired();
    let g_h_c_told = core.hand_eye();
    let g_h_c_true = g_h_c_told * model.hand_eye_error;
    let c_h_g_true = g_h_c_true.inverse();
    let w_h_g0 = model.w_h_g0;
    let tick = model.tick_s;
    let n_pre = (model.preroll_s / tick).round() as i64;
    let n_run = (duration_s / tick).round() as i64 + 1;
    let mut actual = w_h_g0;
    let mut setpoint = w_h_g0;
    // Arm state per coordinate: accumulated set-point s, first lag x1, output y.
    let mut s_acc = Vector6::<f64>::zeros();
    let mut x1 = Vector6::<f64>::zeros();
    let mut y_acc = Vector6::<f64>::zeros();
    let mut in_flight: VecDeque<InFlight> = VecDeque::new();
    let mut alter: VecDeque<(i64, WorldCorrection)> = VecDeque::new();
    let mut trace = Trace::default();
    let n = model.vision_ticks as i64;
    for j in -n_pre..n_run {
        let now = j as f64 * tick;
        let w_h_o = object(now);
        // Capture.
        if j.rem_euclid(n) == 0 {
            let c_h_o_true = (actual * g_h_c_true).inverse() * w_h_o;
            let mut m = estimate_with_intrinsics_error(model, &c_h_o_true);
            let mut dt = [0.0; 3];
            let mut dr = [0.0; 3];
            for i in 0..3 {
                dt[i] = model.noise_m[i] * normal.sample(&mut rng);
                dr[i] = model.noise_rad[i] * normal.sample(&mut rng);
            }
            m = Transform::from_parts(
                (m.translation.vector + nalgebra::Vector3::from(dt)).into(),
                from_vector(&nalgebra::Vector3::from(dr)) * m.rotation,
            );
            in_flight.push_back(InFlight {
                arrival_tick: j + model.vision_delay_ticks as i64,
                c_h_o: m,
                w_h_g: actual,
                capture_s: now,
            });
        }
        // Deliver.
        while in_flight.front().is_some_and(|p| p.arrival_tick <= j) {
            if let Some(p) = in_flight.pop_front() {
                core.on_pose(&p.c_h_o, &p.w_h_g, p.capture_s, now);
            }
        }
        // Record.
        let ideal = w_h_o * h_d.inverse() * c_h_g_true;
        let err = world_motion_between(&actual, &ideal);
        let corr = core.tick(now, &actual);
        if j >= 0 {
            let w = err.rotation_vector();
            trace.t.push(now);
            trace.error.push(Vector6::new(
                err.translation.x,
                err.translation.y,
                err.translation.z,
                w.x,
                w.y,
                w.z,
            ));
            trace.correction.push(corr.as_vector());
        }
        alter.push_back((j + model.alter_delay_ticks as i64, corr));
        // Corrections landing at the start of this interval.
        while alter.front().is_some_and(|(at, _)| *at <= j) {
            if let Some((_, c)) = alter.pop_front() {
                setpoint = c.apply(&setpoint);
                s_acc += c.as_vector();
            }
        }
        // The arm during [j, j+1).
        match model.arm {
            ArmModel::Ideal => {
                actual = setpoint;
                y_acc = s_acc;
                x1 = s_acc;
            }
            ArmModel::Lag {
                tau1_s,
                tau2_s,
                substeps,
            } => {
                let h = tick / substeps as f64;
                let (e1, e2) = ((-h / tau1_s).exp(), (-h / tau2_s).exp());
                for _ in 0..substeps {
                    let x_prev = x1;
                    x1 = s_acc + (x1 - s_acc) * e1;
                    let xm = (x_prev + x1) * 0.5;
                    let y_new = xm + (y_acc - xm) * e2;
                    let d = y_new - y_acc;
                    y_acc = y_new;
                    actual = apply_world_motion(
                        &actual,
                        &WorldCorrection {
                            translation: d.fixed_rows::<3>(0).into(),
                            rotation: d.fixed_rows::<3>(3).into(),
                        }
                        .to_world_motion(),
                    );
                }
            }
        }
    }
    Ok(trace)
}

/// What a pose estimator told slightly wrong intrinsics reports for the true `c_h_o`.
pub fn estimate_with_intrinsics_error(model: &MultiRateModel, c_h_o: &Transform) -> Transform {
    let f = model.focal_px;
    let [dx, dy] = model.principal_point_error_px;
    let rot = from_vector(&nalgebra::Vector3::new(-dy / f, dx / f, 0.0));
    let mut t = rot * c_h_o.translation.vector;
    t.z /= 1.0 + model.focal_error;
    Transform::from_parts(t.into(), rot * c_h_o.rotation)
}

/// The object's pose that the true camera at the model's initial gripper pose sees at the
/// desired pose `h_d`, given the hand-eye transform the core is told.
pub fn start_object(model: &MultiRateModel, g_h_c_told: &Transform, h_d: &Transform) -> Transform {
    model.w_h_g0 * g_h_c_told * model.hand_eye_error * h_d
}
