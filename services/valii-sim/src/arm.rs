//! The simulated arm: the commanded Cartesian set point (nominal path plus accumulated ALTER
//! corrections, in the world or tool frame, cumulative or not) and the arm's response,
//! `G_arm(s) = 1/((1 + 0.003 s)(1 + 0.005 s))` per coordinate, integrated exactly (zero-order
//! hold) at the configured step inside each tick.
//!
//! The six coordinates filtered are the position and the rotation vector of the orientation
//! relative to the starting orientation. Every set point is checked with the PUMA 560 inverse
//! kinematics before it is accepted. Runs in the tick: no allocation, no panic.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use servo_config::link::AlterFrame;

use servo_kinematics::{self as kinematics, IkError};

/// Time constants of `G_arm`, seconds.
pub const TAU: (f64, f64) = (0.003, 0.005);

/// AlterLimits applied to corrections (the profile's, in SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlterLimits {
    pub max_step_m: f64,
    pub max_step_rad: f64,
    pub max_total_m: f64,
    pub max_total_rad: f64,
}

/// Why a correction was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    #[error("accumulated correction past the limit")]
    TotalLimit,
    #[error("set point has no joint solution: {0}")]
    Kinematics(IkError),
}

/// The arm.
#[derive(Debug, Clone)]
pub struct Arm {
    start: Isometry3<f64>,
    r_ref: UnitQuaternion<f64>,
    move_m: Vector3<f64>,
    move_duration_s: f64,
    path_t_s: f64,
    path_running: bool,
    acc_p: Vector3<f64>,
    acc_r: UnitQuaternion<f64>,
    setpoint: Isometry3<f64>,
    setpoint_joints: [f64; 6],
    x1: [f64; 6],
    x2: [f64; 6],
    joints: [f64; 6],
    /// Drift of the actual pose from the one the dynamics give, world axes: its rate (m/s) and
    /// how far it has gone (m).
    drift_rate: Vector3<f64>,
    drift: Vector3<f64>,
}

fn to6(p: &Isometry3<f64>, r_ref: &UnitQuaternion<f64>) -> [f64; 6] {
    let w = (p.rotation * r_ref.inverse()).scaled_axis();
    let t = p.translation.vector;
    [t.x, t.y, t.z, w.x, w.y, w.z]
}

fn from6(v: &[f64; 6], r_ref: &UnitQuaternion<f64>) -> Isometry3<f64> {
    let r = UnitQuaternion::from_scaled_axis(Vector3::new(v[3], v[4], v[5])) * r_ref;
    Isometry3::from_parts(Translation3::new(v[0], v[1], v[2]), r)
}

fn clip(v: Vector3<f64>, max: f64) -> (Vector3<f64>, bool) {
    let n = v.norm();
    if n > max {
        (v * (max / n), true)
    } else {
        (v, false)
    }
}

impl Arm {
    /// The arm at rest at `start_joints_deg`, with a straight nominal move of `move_m` over
    /// `move_duration_s` (zero: stationary).
    pub fn new(
        start_joints_deg: [f64; 6],
        move_m: [f64; 3],
        move_duration_s: f64,
    ) -> Result<Self, IkError> {
        let q = start_joints_deg.map(f64::to_radians);
        let start = kinematics::fk(&q);
        // The start must itself be a valid configuration.
        let q = kinematics::ik(&start, &q)?;
        let r_ref = start.rotation;
        let v = to6(&start, &r_ref);
        Ok(Self {
            start,
            r_ref,
            move_m: Vector3::from(move_m),
            move_duration_s,
            path_t_s: 0.0,
            path_running: false,
            acc_p: Vector3::zeros(),
            acc_r: UnitQuaternion::identity(),
            setpoint: start,
            setpoint_joints: q,
            x1: v,
            x2: v,
            joints: q,
            drift_rate: Vector3::zeros(),
            drift: Vector3::zeros(),
        })
    }

    /// The actual pose drifts from the commanded one at `m_per_s` (world axes) from now on.
    pub fn set_drift(&mut self, m_per_s: [f64; 3]) {
        self.drift_rate = Vector3::from(m_per_s);
    }

    /// How far the actual pose has drifted so far, metres.
    pub fn drift(&self) -> Vector3<f64> {
        self.drift
    }

    /// The nominal path's pose now.
    pub fn nominal(&self) -> Isometry3<f64> {
        let s = if self.move_duration_s > 0.0 {
            (self.path_t_s / self.move_duration_s).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let mut p = self.start;
        p.translation.vector += self.move_m * s;
        p
    }

    /// The nominal path is moving.
    pub fn moving(&self) -> bool {
        self.path_running && self.move_m.norm() > 0.0 && self.path_t_s < self.move_duration_s
    }

    pub fn set_path_running(&mut self, on: bool) {
        self.path_running = on;
    }

    fn compose(
        &self,
        frame: AlterFrame,
        acc_p: &Vector3<f64>,
        acc_r: &UnitQuaternion<f64>,
    ) -> Isometry3<f64> {
        let n = self.nominal();
        match frame {
            AlterFrame::World => Isometry3::from_parts(
                Translation3::from(n.translation.vector + acc_p),
                acc_r * n.rotation,
            ),
            AlterFrame::Tool => n * Isometry3::from_parts(Translation3::from(*acc_p), *acc_r),
        }
    }

    fn accept(
        &mut self,
        frame: AlterFrame,
        acc_p: Vector3<f64>,
        acc_r: UnitQuaternion<f64>,
    ) -> Result<(), Refusal> {
        let sp = self.compose(frame, &acc_p, &acc_r);
        let q = kinematics::ik(&sp, &self.setpoint_joints).map_err(Refusal::Kinematics)?;
        self.acc_p = acc_p;
        self.acc_r = acc_r;
        self.setpoint = sp;
        self.setpoint_joints = q;
        Ok(())
    }

    /// Applies one correction (translation in metres, rotation vector in radians). Returns
    /// whether it was clipped to the per-cycle limit; refuses (changing nothing) past the
    /// accumulated limit or outside the workspace.
    pub fn apply(
        &mut self,
        dp: Vector3<f64>,
        dr: Vector3<f64>,
        cumulative: bool,
        frame: AlterFrame,
        lim: &AlterLimits,
    ) -> Result<bool, Refusal> {
        if !cumulative {
            // Each correction replaces the last: the per-cycle limit holds for the change
            // from one to the next (reconstructed, as is the rest of the profile).
            let (change_p, c1) = clip(dp - self.acc_p, lim.max_step_m);
            let want_r = UnitQuaternion::from_scaled_axis(dr);
            let (change_r, c2) = clip(
                (want_r * self.acc_r.inverse()).scaled_axis(),
                lim.max_step_rad,
            );
            let acc_p = self.acc_p + change_p;
            let acc_r = UnitQuaternion::from_scaled_axis(change_r) * self.acc_r;
            if acc_p.iter().any(|c| c.abs() > lim.max_total_m + 1e-12)
                || acc_r.angle() > lim.max_total_rad + 1e-12
            {
                return Err(Refusal::TotalLimit);
            }
            self.accept(frame, acc_p, acc_r)?;
            return Ok(c1 || c2);
        }
        let (dp, c1) = clip(dp, lim.max_step_m);
        let (dr, c2) = clip(dr, lim.max_step_rad);
        let dq = UnitQuaternion::from_scaled_axis(dr);
        let (acc_p, acc_r) = match frame {
            AlterFrame::World => (self.acc_p + dp, dq * self.acc_r),
            AlterFrame::Tool => {
                let acc = Isometry3::from_parts(Translation3::from(self.acc_p), self.acc_r)
                    * Isometry3::from_parts(Translation3::from(dp), dq);
                (acc.translation.vector, acc.rotation)
            }
        };
        if acc_p.iter().any(|c| c.abs() > lim.max_total_m + 1e-12)
            || acc_r.angle() > lim.max_total_rad + 1e-12
        {
            return Err(Refusal::TotalLimit);
        }
        self.accept(frame, acc_p, acc_r)?;
        Ok(c1 || c2)
    }

    /// Advances the nominal path by `dt_s` (if it runs) and re-checks the set point.
    pub fn advance_path(&mut self, dt_s: f64, frame: AlterFrame) -> Result<(), Refusal> {
        if !self.moving() {
            return Ok(());
        }
        let before = self.path_t_s;
        self.path_t_s += dt_s;
        let (p, r) = (self.acc_p, self.acc_r);
        if let Err(e) = self.accept(frame, p, r) {
            self.path_t_s = before;
            self.path_running = false;
            return Err(e);
        }
        Ok(())
    }

    /// Ends ALTER on the arm: the path stops and the set point stays where it is (the
    /// accumulated correction is folded into the nominal pose, so nothing jumps).
    pub fn freeze(&mut self) {
        self.path_running = false;
        self.start = self.setpoint;
        self.move_m = Vector3::zeros();
        self.path_t_s = 0.0;
        self.acc_p = Vector3::zeros();
        self.acc_r = UnitQuaternion::identity();
    }

    /// Integrates the arm's response over `dt_s` in steps of `step_s`.
    pub fn integrate(&mut self, dt_s: f64, step_s: f64) {
        let u = to6(&self.setpoint, &self.r_ref);
        let steps = (dt_s / step_s).round().max(1.0) as usize;
        let h = dt_s / steps as f64;
        // Exact solution of the cascade for an input held over the step.
        let a1 = (-h / TAU.0).exp();
        let a2 = (-h / TAU.1).exp();
        let k = TAU.0 / (TAU.0 - TAU.1);
        for _ in 0..steps {
            for ((x1, x2), u) in self.x1.iter_mut().zip(self.x2.iter_mut()).zip(u.iter()) {
                let e1 = *x1 - u;
                let e2 = *x2 - u;
                *x1 = u + e1 * a1;
                *x2 = u + e2 * a2 + e1 * k * (a1 - a2);
            }
        }
        self.drift += self.drift_rate * dt_s;
        if let Ok(q) = kinematics::ik(&self.measured(), &self.joints) {
            self.joints = q;
        }
    }

    /// The commanded set point.
    pub fn commanded(&self) -> Isometry3<f64> {
        self.setpoint
    }

    /// The arm's actual pose: where its dynamics took it, plus any drift.
    pub fn measured(&self) -> Isometry3<f64> {
        let mut m = from6(&self.x2, &self.r_ref);
        m.translation.vector += self.drift;
        m
    }

    /// Joint angles of the measured pose, radians.
    pub fn joints(&self) -> [f64; 6] {
        self.joints
    }

    /// Accumulated correction: translation (m) and rotation angle (rad).
    pub fn accumulated(&self) -> (Vector3<f64>, f64) {
        (self.acc_p, self.acc_r.angle())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIM: AlterLimits = AlterLimits {
        max_step_m: 0.002,
        max_step_rad: 0.5 * std::f64::consts::PI / 180.0,
        max_total_m: 0.05,
        max_total_rad: 10.0 * std::f64::consts::PI / 180.0,
    };

    fn arm() -> Arm {
        Arm::new([0.0, 45.0, 180.0, 0.0, 45.0, 0.0], [0.0; 3], 10.0).unwrap()
    }

    #[test]
    fn step_response_follows_g_arm() {
        let mut a = arm();
        let x0 = a.measured().translation.vector.x;
        a.apply(
            Vector3::new(0.001, 0.0, 0.0),
            Vector3::zeros(),
            true,
            AlterFrame::World,
            &LIM,
        )
        .unwrap();
        a.integrate(0.005, 0.001);
        // Step response of 1/((1+t1 s)(1+t2 s)) at t = 5 ms.
        let (t1, t2, t) = (TAU.0, TAU.1, 0.005);
        let y = 1.0 - (t1 * (-t / t1).exp() - t2 * (-t / t2).exp()) / (t1 - t2);
        let got = (a.measured().translation.vector.x - x0) / 0.001;
        assert!((got - y).abs() < 1e-9, "{got} vs {y}");
        a.integrate(0.2, 0.001);
        assert!(((a.measured().translation.vector.x - x0) - 0.001).abs() < 1e-9);
    }

    #[test]
    fn clipping_and_total_limit() {
        let mut a = arm();
        assert!(
            a.apply(
                Vector3::new(0.005, 0.0, 0.0),
                Vector3::zeros(),
                true,
                AlterFrame::World,
                &LIM
            )
            .unwrap()
        );
        assert!((a.accumulated().0.x - 0.002).abs() < 1e-12);
        for _ in 0..24 {
            a.apply(
                Vector3::new(0.002, 0.0, 0.0),
                Vector3::zeros(),
                true,
                AlterFrame::World,
                &LIM,
            )
            .unwrap();
        }
        assert_eq!(
            a.apply(
                Vector3::new(0.002, 0.0, 0.0),
                Vector3::zeros(),
                true,
                AlterFrame::World,
                &LIM
            ),
            Err(Refusal::TotalLimit)
        );
        assert!((a.accumulated().0.x - 0.05).abs() < 1e-9);
    }

    #[test]
    fn non_cumulative_replaces() {
        let mut a = arm();
        a.apply(
            Vector3::new(0.001, 0.0, 0.0),
            Vector3::zeros(),
            false,
            AlterFrame::World,
            &LIM,
        )
        .unwrap();
        a.apply(
            Vector3::new(0.0, 0.001, 0.0),
            Vector3::zeros(),
            false,
            AlterFrame::World,
            &LIM,
        )
        .unwrap();
        let (p, _) = a.accumulated();
        assert!(p.x.abs() < 1e-12 && (p.y - 0.001).abs() < 1e-12);
    }

    #[test]
    fn unreachable_set_point_is_refused() {
        let big = AlterLimits {
            max_step_m: 10.0,
            max_step_rad: 1.0,
            max_total_m: 10.0,
            max_total_rad: 1.0,
        };
        let mut a = arm();
        let before = a.commanded();
        assert!(matches!(
            a.apply(
                Vector3::new(2.0, 0.0, 0.0),
                Vector3::zeros(),
                true,
                AlterFrame::World,
                &big
            ),
            Err(Refusal::Kinematics(_))
        ));
        assert_eq!(a.commanded(), before);
    }
}
