//! Models to design and check the controllers on: the single-rate design model of the paper's
//! section 4.2 ([`design_model`]), the multi-rate six-coordinate simulation that drives the same
//! [`crate::ControlCore`] as the real-time loop ([`multirate`]), the scenarios ([`scenario`]) and
//! the metrics ([`metrics`]). Offline code: allocates freely, never runs in the control loop.

pub mod design_model;
pub mod metrics;
pub mod multirate;
pub mod run;
pub mod scenario;

pub use metrics::{StepMetrics, TrackingMetrics};
pub use scenario::Scenario;
