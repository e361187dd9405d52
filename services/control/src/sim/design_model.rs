//! The single-rate design model of the paper's section 4.2 (figure 4), one coordinate at the
//! vision period T2: reference r (the object), output y (the camera), error e = r - y,
//! controller C(z) on e, loop plant `z^-1 G'_robot(z)`. Both pose-estimation and motion
//! transformations are taken as exact, as in the paper's simplification.

use crate::{
    ControlError,
    design::{Plant, TransferFunction},
    discrete::DiscreteController,
    sim::scenario::Scenario,
};

/// A simulated run of the design model.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DesignRun {
    /// Sample times, seconds (k T2).
    pub t: Vec<f64>,
    pub reference: Vec<f64>,
    pub output: Vec<f64>,
    pub error: Vec<f64>,
    /// Controller output (increment per tick).
    pub control: Vec<f64>,
}

/// Simulates `controller` on `plant` (the loop plant, delay included) for `scenario` in unit
/// scale, sampled every `t2_s` seconds for `duration_s`.
pub fn simulate(
    plant: &Plant,
    controller: &TransferFunction,
    scenario: Scenario,
    t2_s: f64,
    duration_s: f64,
) -> Result<DesignRun, ControlError> {
    if !(t2_s > 0.0 && duration_s > 0.0 && duration_s / t2_s < 1e7) {
        return Err(ControlError::BadSimulation {
            what: "duration",
            reason: format!("need 0 < T2 ({t2_s}) and a positive duration ({duration_s})"),
        });
    }
    let p = plant.to_z_inverse()?;
    if p.numerator.first().is_some_and(|&b0| b0 != 0.0) {
        return Err(ControlError::BadSimulation {
            what: "plant",
            reason: "the loop plant must have at least one sample of delay".into(),
        });
    }
    // The plant as a difference equation too: y_k from past u.
    // With b0 = 0, y_k = b1 u_{k-1} + b2 u_{k-2} + ... - a1 y_{k-1} - ...: step it on u_{k-1}
    // with the numerator shifted by one.
    let mut plant_eq = DiscreteController::from_coefficients(&p.numerator[1..], &p.denominator)?;
    let mut c = DiscreteController::new(controller)?;
    let n = (duration_s / t2_s).round() as usize + 1;
    let mut run = DesignRun::default();
    let mut u_prev = 0.0;
    for k in 0..n {
        let t = k as f64 * t2_s;
        let y = plant_eq.step(u_prev);
        let r = scenario.unit_reference(t);
        let e = r - y;
        let u = c.step(e);
        run.t.push(t);
        run.reference.push(r);
        run.output.push(y);
        run.error.push(e);
        run.control.push(u);
        u_prev = u;
    }
    Ok(run)
}
