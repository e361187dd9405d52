//! The errors of the control library: bad controller coefficients, impossible designs, bad
//! simulation settings. Each names what was wrong and the value that made it so.

use thiserror::Error;

/// What can go wrong building a controller, designing one or setting up a simulation.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ControlError {
    /// A difference equation longer than the fixed capacity of [`crate::discrete::MAX_ORDER`].
    #[error("{which} has order {order}, more than the supported {max}")]
    OrderTooHigh {
        which: &'static str,
        order: usize,
        max: usize,
    },
    /// A polynomial or transfer function with no coefficients, or a zero leading coefficient.
    #[error("{which}: {reason}")]
    BadPolynomial { which: &'static str, reason: String },
    /// A coefficient or parameter that is NaN or infinite.
    #[error("{what} is not finite ({value})")]
    NotFinite { what: &'static str, value: f64 },
    /// A parameter outside its range.
    #[error("{what} = {value} is out of range: {expected}")]
    OutOfRange {
        what: &'static str,
        value: f64,
        expected: &'static str,
    },
    /// The pole-placement design needs at least `2n - 1` poles for a plant of order n.
    #[error(
        "pole placement for a plant of order {plant_order} needs at least {min} closed-loop poles, got {got}"
    )]
    PoleCount {
        plant_order: usize,
        min: usize,
        got: usize,
    },
    /// Complex poles must come in conjugate pairs for a real controller.
    #[error("pole {index} ({re}{im:+}i) has no complex conjugate in the list")]
    UnpairedPole { index: usize, re: f64, im: f64 },
    /// A pole string that does not parse.
    #[error("pole {index} ({text:?}): {reason}")]
    BadPole {
        index: usize,
        text: String,
        reason: String,
    },
    /// The plant must be strictly proper (deg B < deg A) for this design.
    #[error(
        "the plant must be strictly proper: numerator degree {num_degree} >= denominator degree {den_degree}"
    )]
    NotStrictlyProper {
        num_degree: usize,
        den_degree: usize,
    },
    /// A and B share a root: the Sylvester system is singular.
    #[error("the Sylvester system A P + B Q = D is singular: A and B have a common factor")]
    SingularSylvester,
    /// The polynomial root finder did not converge.
    #[error("could not find the roots of a degree-{degree} polynomial")]
    RootsFailed { degree: usize },
    /// Something that makes no sense for a simulation (a duration of zero, no vision ticks...).
    #[error("simulation setting {what}: {reason}")]
    BadSimulation { what: &'static str, reason: String },
}
