//! Estimating the object's motion in the world frame for our tracking controller: one
//! Kalman filter (position, velocity, acceleration) per world coordinate of `W_H_O = W_H_G G_H_C C_H_O`
//! (translation, and rotation as an error-state rotation vector about the current estimate),
//! with a jump detector: an innovation beyond `jump_sigmas` standard deviations resets the
//! position to the measurement and makes velocity and acceleration uncertain again, so a step
//! does not wind the velocity up and the start of a motion is learned from the next samples.
//! Beside each kinematic filter runs the hypothesis of the object at rest (a slowly forgetting
//! mean); the prediction blends the two by how significant the estimated velocity is, so an
//! object at rest is held as still as many images allow and a moving one is extrapolated.
//!
//! A second, smoother set of filters runs beside for coasting through vision outages
//! ([`ObjectTracker::predict_coast`]): far less process noise (`coast_jerk_sigma_*`), so the
//! velocity and acceleration they estimate are averaged over a second or more of samples and
//! can be extrapolated across an outage of a second, where the tick-level filters' estimates
//! (stiff enough to follow a manoeuvre within a few samples, their acceleration as noisy as
//! 20 to 140 mm/s^2 at one pose per 28 ms tick) cannot.
//!
//! Runs in the control loop: never allocates, blocks or panics (a non-finite sample is ignored).

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use servo_geometry::{Transform, from_vector, to_vector};

use crate::motion_models::MotionModels;

/// A one-dimensional Kalman filter on position, velocity and acceleration, driven by white jerk
/// of spectral density `q` (the constant-acceleration model: a constant velocity is followed with
/// no lag, an accelerating object with little).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KinematicFilter {
    /// Position, velocity, acceleration.
    pub x: Vector3<f64>,
    /// Covariance.
    pub p: Matrix3<f64>,
    /// Measurement variance.
    r: f64,
    /// Jerk spectral density.
    q: f64,
    jump_sigmas: f64,
    /// Velocity and acceleration variances at the start and after a jump.
    v0_var: f64,
    a0_var: f64,
    /// Adaptive factor on `q` in [1/ADAPT_RANGE, 1]: shrinks while the innovations are smaller
    /// than predicted (the object is quiet, estimates average more samples), grows back when they
    /// are larger (the object manoeuvres).
    q_scale: f64,
    /// The process noise stays as set (no adaptation): the coasting filters.
    fixed_q: bool,
    /// Running mean of the normalised innovation squared.
    nis: f64,
    /// Velocity and acceleration to extrapolate with: the estimate's, once confirmed (see
    /// [`KinematicFilter::update`]).
    pub ff: [f64; 2],
    /// Sign of the last innovation beyond the noise band (0: within it).
    last_sign: i8,
    /// A run of innovations beyond the band not yet told to be a step or a motion: the
    /// measurement that started it, and how many samples it has lasted (0: none pending).
    anchor: f64,
    pending: u8,
    /// The object-at-rest hypothesis: a constant position with a slow drift, estimated beside
    /// the kinematic one. Its position and variance.
    pub rest: f64,
    pub rest_var: f64,
    /// Sign of the last innovation of the rest estimate beyond [`REST_BREAK_SIGMAS`].
    rest_sign: i8,
    /// Time step of the last prediction, seconds.
    dt: f64,
}

/// An innovation beyond this many measurement standard deviations must be followed by one of
/// the same sign before the velocity and acceleration it produced are extrapolated.
pub const CONFIRM_SIGMAS: f64 = 6.0;

/// The run is a motion once a measurement lies this many standard deviations of a difference
/// of two measurements away from the one that started it; if the measurements stay put for
/// [`STEP_SAMPLES`] samples it was a step.
pub const CONFIRM_MOVE_SIGMAS: f64 = 3.0;

/// Samples a run may stay put before it is taken as a step: the velocity and acceleration it
/// wound up are rolled back to those from before it.
pub const STEP_SAMPLES: u8 = 2;

/// Sample periods below which a run is judged by the measurements ([`CONFIRM_MOVE_SIGMAS`])
/// rather than by the sign of the next innovation (the paper's 224 ms is above, one pose per
/// 28 or 56 ms tick below).
pub const JUDGE_BY_MEASUREMENTS_BELOW_S: f64 = 0.15;

/// Drift of the at-rest hypothesis, as a variance in units of the measurement variance per
/// second: at the paper's 224 ms vision period it averages about the last 10 samples, at 28 ms
/// about the last 27.
pub const REST_DRIFT_PER_S: f64 = 0.05;

/// Two consecutive innovations of the rest estimate beyond this many standard deviations, of
/// one sign, mean the object moves: the rest estimate restarts from the kinematic one.
pub const REST_BREAK_SIGMAS: f64 = 3.0;

/// The moving hypothesis takes half the weight when the confirmed velocity is this many of its
/// standard deviations from zero (or the shrinkage's, if larger).
pub const MOVING_SIGMAS: f64 = 2.0;

/// How far the adaptive process noise may go below the configured one.
pub const ADAPT_RANGE: f64 = 100.0;

impl KinematicFilter {
    /// A filter with measurement standard deviation `meas_sigma`, jerk `jerk_sigma` (square root
    /// of the spectral density), the velocity and acceleration standard deviations to assume at
    /// the start and after a jump, and the jump threshold in standard deviations.
    pub fn new(
        meas_sigma: f64,
        jerk_sigma: f64,
        v0_sigma: f64,
        a0_sigma: f64,
        jump_sigmas: f64,
    ) -> Self {
        let r = meas_sigma * meas_sigma;
        let mut f = Self {
            x: Vector3::zeros(),
            p: Matrix3::zeros(),
            r,
            q: jerk_sigma * jerk_sigma,
            jump_sigmas,
            v0_var: v0_sigma * v0_sigma,
            a0_var: a0_sigma * a0_sigma,
            q_scale: 1.0,
            fixed_q: false,
            nis: 1.0,
            ff: [0.0; 2],
            last_sign: 0,
            anchor: 0.0,
            pending: 0,
            rest: 0.0,
            rest_var: r,
            rest_sign: 0,
            dt: 0.0,
        };
        f.init(0.0);
        f
    }

    /// Starts at a measured position, at rest.
    pub fn init(&mut self, z: f64) {
        self.q_scale = 1.0;
        self.nis = 1.0;
        self.ff = [0.0; 2];
        self.last_sign = 0;
        self.pending = 0;
        self.rest = z;
        self.rest_var = self.r;
        self.rest_sign = 0;
        self.x = Vector3::new(z, 0.0, 0.0);
        self.p = Matrix3::from_diagonal(&Vector3::new(self.r, self.v0_var, self.a0_var));
    }

    /// Sets the jerk (square root of its spectral density) the filter assumes from now on.
    pub fn set_jerk_sigma(&mut self, jerk_sigma: f64) {
        if jerk_sigma.is_finite() && jerk_sigma > 0.0 {
            self.q = jerk_sigma * jerk_sigma;
        }
    }

    /// A filter for coasting: the given jerk fixed (no adaptation), jumps only beyond
    /// `jump_sigmas`.
    pub fn for_coasting(mut self, jerk_sigma: f64, jump_sigmas: f64) -> Self {
        self.set_jerk_sigma(jerk_sigma);
        self.fixed_q = true;
        self.jump_sigmas = jump_sigmas;
        self
    }

    /// The motion `dt` seconds ahead at the estimate's own velocity and acceleration (the
    /// position offset from its estimate).
    pub fn motion(&self, dt: f64) -> f64 {
        self.x[1] * dt + 0.5 * self.x[2] * dt * dt
    }

    /// Propagates the estimate by `dt` seconds.
    pub fn predict(&mut self, dt: f64) {
        let f = Matrix3::new(1.0, dt, 0.5 * dt * dt, 0.0, 1.0, dt, 0.0, 0.0, 1.0);
        let (d2, d3, d4, d5) = (dt * dt, dt * dt * dt, dt.powi(4), dt.powi(5));
        let q = Matrix3::new(
            d5 / 20.0,
            d4 / 8.0,
            d3 / 6.0,
            d4 / 8.0,
            d3 / 3.0,
            d2 / 2.0,
            d3 / 6.0,
            d2 / 2.0,
            dt,
        ) * (self.q * self.q_scale);
        self.x = f * self.x;
        self.p = f * self.p * f.transpose() + q;
        self.rest_var += REST_DRIFT_PER_S * self.r * dt;
        self.dt = dt;
    }

    /// Moves the origin of the position coordinate by `d` (the rotation filters fold their
    /// position into a reference orientation after each step).
    pub fn shift(&mut self, d: f64) {
        self.x[0] -= d;
        self.rest -= d;
        self.anchor -= d;
    }

    /// Takes a position measurement; returns true if it was treated as a jump (the position is
    /// taken as measured, velocity and acceleration kept but made uncertain again).
    pub fn update(&mut self, z: f64) -> bool {
        let nu = z - self.x[0];
        let s = self.p[(0, 0)] + self.r;
        if nu * nu > self.jump_sigmas * self.jump_sigmas * s {
            self.x[0] = z;
            self.p = Matrix3::from_diagonal(&Vector3::new(
                self.r,
                self.p[(1, 1)].max(self.v0_var),
                self.p[(2, 2)].max(self.a0_var),
            ));
            self.q_scale = 1.0;
            self.nis = 1.0;
            self.last_sign = 0;
            self.pending = 0;
            self.rest = z;
            self.rest_var = self.r;
            self.rest_sign = 0;
            return true;
        }
        self.nis = 0.8 * self.nis + 0.2 * (nu * nu / s);
        if self.fixed_q {
            self.q_scale = 1.0;
        } else if self.nis > 3.0 {
            self.q_scale = (self.q_scale * 2.0).min(1.0);
        } else if self.nis < 1.5 {
            self.q_scale = (self.q_scale / 1.2).max(1.0 / ADAPT_RANGE);
        }
        let k = self.p.column(0) / s;
        self.x += k * nu;
        // Joseph form keeps P symmetric and positive.
        let ikh = Matrix3::identity() - k * Vector3::new(1.0, 0.0, 0.0).transpose();
        self.p = ikh * self.p * ikh.transpose() + k * k.transpose() * self.r;
        // A step and the start of a motion give the same first innovation; only the next
        // samples tell them apart. An innovation beyond the noise band updates the estimate at
        // once, but the velocity and acceleration it produced are extrapolated only once the
        // samples after it show a motion.
        let sign = if nu.abs() > CONFIRM_SIGMAS * self.r.sqrt() {
            nu.signum() as i8
        } else {
            0
        };
        if self.dt >= JUDGE_BY_MEASUREMENTS_BELOW_S {
            // At long sample periods the estimate overshoots the measurement at the next
            // sample after a step, so the sign of the innovation changes; after the start of
            // a motion it keeps its sign. A run pending from shorter periods before a gap in
            // the poses is dropped, not judged later against a stale first measurement.
            self.pending = 0;
            if sign == 0 || sign == self.last_sign {
                self.ff = [self.x[1], self.x[2]];
            }
        } else {
            // At short periods the estimate converges on a step over several samples with the
            // innovation keeping its sign, as it does at the start of a motion: the measurements
            // decide. A motion moves them away from the one that started the run; after a step
            // they stay put, and after STEP_SAMPLES of that the velocity and acceleration the
            // step wound up are rolled back to the extrapolated ones from before it.
            if self.pending > 0 {
                if (z - self.anchor).abs() > CONFIRM_MOVE_SIGMAS * (2.0 * self.r).sqrt() {
                    self.pending = 0;
                } else if self.pending >= STEP_SAMPLES {
                    self.x[1] = self.ff[0];
                    self.x[2] = self.ff[1];
                    self.pending = 0;
                } else {
                    self.pending += 1;
                }
            } else if sign != 0 && sign != self.last_sign {
                self.anchor = z;
                self.pending = 1;
            }
            if self.pending == 0 {
                self.ff = [self.x[1], self.x[2]];
            }
        }
        self.last_sign = sign;
        self.update_rest(z);
        false
    }

    /// The at-rest hypothesis: a running mean that forgets slowly. While the object moves its
    /// innovations leave the band one sign after the other and it restarts from the kinematic
    /// estimate, so it is ready the moment the object stops.
    fn update_rest(&mut self, z: f64) {
        let nu = z - self.rest;
        let s = self.rest_var + self.r;
        let sign = if nu * nu > REST_BREAK_SIGMAS * REST_BREAK_SIGMAS * s {
            nu.signum() as i8
        } else {
            0
        };
        if sign != 0 && sign == self.rest_sign {
            self.rest = self.x[0];
            self.rest_var = self.p[(0, 0)];
            self.rest_sign = 0;
            return;
        }
        self.rest_sign = sign;
        let k = self.rest_var / s;
        self.rest += k * nu;
        self.rest_var *= 1.0 - k;
    }

    /// The weight of the moving hypothesis, from how far the confirmed velocity and
    /// acceleration are from zero together, in units of `c` times their covariance (`c` = 0:
    /// always moving): with `z^2 = [v a] P_va^-1 [v a]^T / 2` (per degree of freedom, so that
    /// noise alone scores as it did on the velocity alone), `z^4 / (z^4 + c^2)`, a sharp
    /// switch, so a motion well known to be non-zero is extrapolated in full. The acceleration
    /// counts as much as the velocity: an oscillating object's velocity crosses zero at each
    /// turn, where its acceleration is largest, and it is not at rest there.
    pub fn moving_weight(&self, c: f64) -> f64 {
        if c <= 0.0 {
            return 1.0;
        }
        let (v, a) = (self.ff[0], self.ff[1]);
        let (pvv, pva, paa) = (self.p[(1, 1)], self.p[(1, 2)], self.p[(2, 2)]);
        let det = pvv * paa - pva * pva;
        let z2 = if det > 0.0 && det.is_finite() {
            0.5 * (v * v * paa - 2.0 * v * a * pva + a * a * pvv) / det
        } else if pvv > 0.0 {
            v * v / pvv
        } else {
            return 1.0;
        };
        let z4 = z2 * z2;
        z4 / (z4 + c * c)
    }

    /// The position predicted `dt` seconds ahead from the blend of the object at rest and the
    /// object moving, the moving one weighted by `w`: with constant acceleration at the
    /// velocity and acceleration given (already shrunk), mixed with the oscillating hypotheses
    /// `m` by their probabilities.
    fn blend(&self, w: f64, m: Option<&MotionModels>, v: f64, a: f64, dt: f64) -> f64 {
        let ca = self.x[0] + v * dt + 0.5 * a * dt * dt;
        let moving = m.map_or(ca, |m| mix_models(m, ca, dt));
        (1.0 - w) * self.rest + w * moving
    }
}

/// The coasting filters' jerk unless set ([`ObjectTracker::with_coast_jerk_sigmas`]): m/s^3.
pub const COAST_JERK_SIGMA_M_S3: f64 = 0.01;
/// The same for rotation, rad/s^3 (1 degree/s^3).
pub const COAST_JERK_SIGMA_RAD_S3: f64 = 0.017_453_292_519_943_295;
/// The coasting filters take an innovation beyond this many standard deviations as a jump (their
/// small process noise makes the band narrow: a manoeuvre must not reset them).
pub const COAST_JUMP_SIGMAS: f64 = 25.0;

/// The object's world pose and its velocity, estimated from pose samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectTracker {
    pos: [KinematicFilter; 3],
    /// The smoother filters for coasting, the same coordinates (rotation about `rot` too).
    coast_pos: [KinematicFilter; 3],
    coast_rot: [KinematicFilter; 3],
    /// The oscillating-motion hypotheses beside `pos` and `rot_axes`
    /// ([`crate::motion_models`]; off unless set).
    pos_models: [MotionModels; 3],
    rot_models: [MotionModels; 3],
    /// The oscillators run, and their predictions are used, once poses come at least this far
    /// apart, seconds; at shorter periods they are left alone (no work on the loop's path for
    /// predictions it does not use) and restart from the constant-acceleration filters'
    /// estimate when the period grows past it again (`models_stale`).
    models_from_period_s: f64,
    models_stale: bool,
    /// Error-state filters: position part is the rotation vector about `rot`, kept at zero
    /// between updates; velocity part the world-frame angular velocity.
    rot_axes: [KinematicFilter; 3],
    rot: UnitQuaternion<f64>,
    /// Time of the estimate, seconds.
    t: f64,
    initialised: bool,
    /// After a gap longer than this (seconds) the filter restarts from the next sample.
    restart_gap_s: f64,
    /// Velocity and acceleration enter the prediction shrunk by `x^2 / (x^2 + (k sigma)^2)`:
    /// an estimate within noise of zero is not extrapolated (the object at rest stays still).
    shrink_sigmas: [f64; 2],
    jumps: u64,
}

impl ObjectTracker {
    /// `meas_sigma_*` of one pose sample, `jerk_sigma_*` of the object's motion (square roots of
    /// the spectral densities, per second cubed).
    pub fn new(
        meas_sigma_m: f64,
        meas_sigma_rad: f64,
        jerk_sigma_m: f64,
        jerk_sigma_rad: f64,
        jump_sigmas: f64,
    ) -> Self {
        let t = KinematicFilter::new(meas_sigma_m, jerk_sigma_m, 0.1, 0.5, jump_sigmas);
        let r = KinematicFilter::new(meas_sigma_rad, jerk_sigma_rad, 0.1, 0.5, jump_sigmas);
        let ct = t.for_coasting(COAST_JERK_SIGMA_M_S3, COAST_JUMP_SIGMAS);
        let cr = r.for_coasting(COAST_JERK_SIGMA_RAD_S3, COAST_JUMP_SIGMAS);
        let off = MotionModels::new(&[], 0.0, 1.0, 0.0, 0.0);
        Self {
            pos: [t; 3],
            coast_pos: [ct; 3],
            coast_rot: [cr; 3],
            pos_models: [off; 3],
            rot_models: [off; 3],
            models_from_period_s: 0.0,
            models_stale: false,
            rot_axes: [r; 3],
            rot: UnitQuaternion::identity(),
            t: 0.0,
            initialised: false,
            restart_gap_s: 1.0,
            shrink_sigmas: [0.0; 2],
            jumps: 0,
        }
    }

    /// True once a sample has been taken.
    pub fn is_initialised(&self) -> bool {
        self.initialised
    }

    /// Sets the jerk the coasting filters assume, translation (m/s^3) and rotation (rad/s^3),
    /// square roots of the spectral densities.
    pub fn with_coast_jerk_sigmas(mut self, translation: f64, rotation: f64) -> Self {
        for f in &mut self.coast_pos {
            f.set_jerk_sigma(translation);
        }
        for f in &mut self.coast_rot {
            f.set_jerk_sigma(rotation);
        }
        self
    }

    /// Oscillating-motion hypotheses ([`crate::motion_models`]) at the angular frequencies
    /// `omegas` (rad/s; empty: none), beside the constant-acceleration filters, their
    /// acceleration (square roots of the spectral densities) for translation (m/s^2) and
    /// rotation (rad/s^2), the probability per sample of a switch between models, and the pose
    /// period from which their predictions are used (seconds; 0: always). Call before the
    /// first sample.
    pub fn with_motion_models(
        mut self,
        omegas: &[f64],
        accel_sigma_m: f64,
        accel_sigma_rad: f64,
        switch: f64,
        from_period_s: f64,
    ) -> Self {
        self.models_from_period_s = from_period_s.max(0.0);
        let (t, r) = (&self.pos[0], &self.rot_axes[0]);
        self.pos_models =
            [MotionModels::new(omegas, accel_sigma_m, t.r.sqrt(), t.v0_var.sqrt(), switch); 3];
        self.rot_models =
            [MotionModels::new(omegas, accel_sigma_rad, r.r.sqrt(), r.v0_var.sqrt(), switch); 3];
        self
    }

    /// The probability of the constant-acceleration model, per translation coordinate and per
    /// rotation axis (1 with no oscillating hypotheses).
    pub fn ca_probabilities(&self) -> ([f64; 3], [f64; 3]) {
        (
            self.pos_models.map(|m| m.ca_probability()),
            self.rot_models.map(|m| m.ca_probability()),
        )
    }

    /// The time of the estimate: the capture time of the newest sample taken, seconds.
    pub fn time_s(&self) -> f64 {
        self.t
    }

    /// After a gap in the samples longer than `s` seconds (1 s unless set) the filter restarts
    /// from the next sample at rest; within it the estimate goes on across the gap (a coast
    /// through a vision outage keeps the velocity it coasted on).
    pub fn with_restart_gap_s(mut self, s: f64) -> Self {
        if s.is_finite() && s > 0.0 {
            self.restart_gap_s = s;
        }
        self
    }

    /// How many samples were treated as jumps (per coordinate) since the start.
    pub fn jumps(&self) -> u64 {
        self.jumps
    }

    /// Forgets everything.
    pub fn reset(&mut self) {
        self.initialised = false;
        self.jumps = 0;
    }

    /// Takes a sample of `W_H_O` captured at `t` seconds. Samples older than the estimate or
    /// non-finite are ignored.
    pub fn update(&mut self, w_h_o: &Transform, t: f64) {
        let p = w_h_o.translation.vector;
        let q = w_h_o.rotation;
        if !(t.is_finite()
            && p.iter().all(|v| v.is_finite())
            && q.coords.iter().all(|v| v.is_finite()))
        {
            return;
        }
        if !self.initialised || t - self.t > self.restart_gap_s {
            for i in 0..3 {
                self.pos[i].init(p[i]);
                self.rot_axes[i].init(0.0);
                self.pos_models[i].init(p[i]);
                self.rot_models[i].init(0.0);
                self.coast_pos[i].init(p[i]);
                self.coast_rot[i].init(0.0);
            }
            self.rot = q;
            self.t = t;
            self.initialised = true;
            self.models_stale = false;
            return;
        }
        let dt = t - self.t;
        if dt < 0.0 {
            return;
        }
        let models = if dt < self.models_from_period_s {
            self.models_stale = true;
            Models::Skip
        } else if self.models_stale {
            self.models_stale = false;
            Models::Restart
        } else {
            Models::Step
        };
        self.advance(dt, models == Models::Step);
        self.t = t;
        for i in 0..3 {
            if update_with_models(&mut self.pos[i], &mut self.pos_models[i], p[i], models) {
                self.jumps += 1;
            }
            self.coast_pos[i].update(p[i]);
        }
        let nu = to_vector(&(q * self.rot.inverse()));
        let mut dx = Vector3::zeros();
        for i in 0..3 {
            if update_with_models(
                &mut self.rot_axes[i],
                &mut self.rot_models[i],
                nu[i],
                models,
            ) {
                self.jumps += 1;
            }
            self.coast_rot[i].update(nu[i]);
            dx[i] = self.rot_axes[i].x[0];
            self.rot_axes[i].shift(dx[i]);
            self.coast_rot[i].shift(dx[i]);
            self.rot_models[i].shift(dx[i]);
        }
        self.rot = from_vector(&dx) * self.rot;
    }

    /// Propagates every filter by `dt`, the oscillators too if `models`.
    fn advance(&mut self, dt: f64, models: bool) {
        let mut dx = Vector3::zeros();
        for i in 0..3 {
            if models {
                self.pos_models[i].predict(dt);
                self.rot_models[i].predict(dt);
            }
            self.pos[i].predict(dt);
            self.rot_axes[i].predict(dt);
            self.coast_pos[i].predict(dt);
            self.coast_rot[i].predict(dt);
            // The predicted rotation-vector offset is folded into the reference orientation.
            dx[i] = self.rot_axes[i].x[0];
            self.rot_axes[i].shift(dx[i]);
            self.coast_rot[i].shift(dx[i]);
            self.rot_models[i].shift(dx[i]);
        }
        self.rot = from_vector(&dx) * self.rot;
    }

    /// The velocity (m/s) and angular velocity (rad/s, world axes) estimates, shrunk.
    pub fn velocity(&self) -> (Vector3<f64>, Vector3<f64>) {
        self.derivative(1)
    }

    /// The acceleration estimates (m/s^2, rad/s^2), shrunk.
    pub fn acceleration(&self) -> (Vector3<f64>, Vector3<f64>) {
        self.derivative(2)
    }

    fn derivative(&self, k: usize) -> (Vector3<f64>, Vector3<f64>) {
        let (p, r) = (&self.pos, &self.rot_axes);
        let f = |f: &KinematicFilter, c: f64| {
            let x = f.ff[k - 1];
            let v = c * f.p[(k, k)];
            if v > 0.0 { x * x * x / (x * x + v) } else { x }
        };
        let ct = self.shrink_sigmas[0] * self.shrink_sigmas[0];
        let cr = self.shrink_sigmas[1] * self.shrink_sigmas[1];
        (
            Vector3::new(f(&p[0], ct), f(&p[1], ct), f(&p[2], ct)),
            Vector3::new(f(&r[0], cr), f(&r[1], cr), f(&r[2], cr)),
        )
    }

    /// Sets the shrinkage of velocity and acceleration in the prediction, for translation and
    /// for rotation (0: none).
    pub fn with_shrink_sigmas(mut self, translation: f64, rotation: f64) -> Self {
        self.shrink_sigmas = [translation.max(0.0), rotation.max(0.0)];
        self
    }

    /// The pose at time `t` predicted for coasting: from the tick-level filters' position (the
    /// smoother ones lag a moving object) on with the smoother filters' velocity and
    /// acceleration.
    pub fn predict_coast(&self, t: f64) -> Transform {
        let dt = t - self.t;
        let (c, r) = (&self.coast_pos, &self.coast_rot);
        let p = Vector3::new(
            self.pos[0].x[0] + c[0].motion(dt),
            self.pos[1].x[0] + c[1].motion(dt),
            self.pos[2].x[0] + c[2].motion(dt),
        );
        let r = Vector3::new(
            self.rot_axes[0].x[0] + r[0].motion(dt),
            self.rot_axes[1].x[0] + r[1].motion(dt),
            self.rot_axes[2].x[0] + r[2].motion(dt),
        );
        Transform::from_parts(p.into(), from_vector(&r) * self.rot)
    }

    /// The predicted pose at time `t`: per coordinate, the blend of the object at rest and the
    /// object moving with constant acceleration from the last estimate, weighted by how
    /// significant the estimated motion is; with oscillating hypotheses, that blend weighted by
    /// the constant-acceleration model's probability and the oscillators' predictions by theirs.
    pub fn predict(&self, t: f64) -> Transform {
        let dt = t - self.t;
        let (v, w) = self.velocity();
        let (a, al) = self.acceleration();
        let ct = self.shrink_sigmas[0].max(MOVING_SIGMAS).powi(2);
        let cr = self.shrink_sigmas[1].max(MOVING_SIGMAS).powi(2);
        let mut p = Vector3::zeros();
        let mut r = Vector3::zeros();
        for i in 0..3 {
            let f = &self.pos[i];
            let m = (!self.models_stale).then_some(&self.pos_models[i]);
            p[i] = f.blend(f.moving_weight(ct), m, v[i], a[i], dt);
            let f = &self.rot_axes[i];
            let m = (!self.models_stale).then_some(&self.rot_models[i]);
            r[i] = f.blend(f.moving_weight(cr), m, w[i], al[i], dt);
        }
        Transform::from_parts(p.into(), from_vector(&r) * self.rot)
    }
}

/// What the oscillators do with a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Models {
    /// Poses come faster than they are used at: left alone.
    Skip,
    /// Used again after a skip: restarted from the constant-acceleration filter's estimate.
    Restart,
    /// Predicted and updated.
    Step,
}

/// One coordinate's sample into its constant-acceleration filter and its oscillators; true if
/// the filter took it as a jump (the oscillators then restart from the filter's estimate).
fn update_with_models(
    f: &mut KinematicFilter,
    m: &mut MotionModels,
    z: f64,
    models: Models,
) -> bool {
    let (nu, s) = (z - f.x[0], f.p[(0, 0)] + f.r);
    let jump = f.update(z);
    match models {
        Models::Skip => {}
        Models::Step if !jump => m.update(z, nu, s),
        Models::Step | Models::Restart => m.restart_at(f.x[0], f.x[1], f.p[(1, 1)]),
    }
    jump
}

/// The constant-acceleration filter's moving prediction `ca` weighted by its probability and
/// the oscillators' `dt` ahead by theirs.
fn mix_models(m: &MotionModels, ca: f64, dt: f64) -> f64 {
    match m.oscillators_ahead(dt) {
        Some(o) => {
            let w = m.ca_probability();
            w * ca + (1.0 - w) * o
        }
        None => ca,
    }
}

#[cfg(test)]
mod oscillating_hypotheses;
#[cfg(test)]
mod tests;
