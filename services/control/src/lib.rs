//! The control laws of the visual-servoing loop, the models they are designed and checked on,
//! and the six-coordinate core the real-time loop calls (Vargas et al. 1999, sections 2 and 4).
//!
//! - [`adaptive_gain`]: ViSP's adaptive gain `lambda(|e|)`, an option of the proportional
//!   controller and of our tracking controller's feedback.
//! - [`discrete`]: the general discrete controller of equation (5), allocation-free.
//! - [`design`]: the single-rate design model's plant, pole placement (`A P + B Q = D`), the Smith
//!   predictor of equation (8), proportional control, closed-loop poles.
//! - [`object_motion`]: our object-motion estimator (Kalman filters on position, velocity and
//!   acceleration of the world pose, with jump detection and adaptive process noise).
//! - [`six_axis`]: [`ControlCore`], section 4.1's six coordinates, one controller each, increments
//!   spread over the 28 ms ticks; our tracking controller on the same interface.
//! - [`sim`]: the design model, the multi-rate six-coordinate simulation, scenarios and metrics.
//!
//! The real-time process is built on [`ControlCore`]: `rt_loop` (the loop, one tick per request),
//! `safety`, `arm_guard`, `arming` and `arm_pose` (what bounds and re-bases it), the links it
//! drives (`valii_link`, `rsi_link`, `egm_link`, all [`rt_loop::AlterLink`]s), `rt_thread` (the
//! real-time thread from setup to the loop's end), `ipc_thread` (iceoryx2 and the files, off the
//! real-time thread), `summary` (`control-summary.json`); `main.rs` starts and joins them.

pub mod adaptive_gain;
pub mod alter_wire;
pub mod arm_guard;
pub mod arm_pose;
pub mod arming;
pub mod design;
pub mod discrete;
pub mod egm_link;
pub mod error;
pub mod ipc_thread;
pub mod motion_models;
pub mod object_motion;
pub mod poly;
pub mod rsi_link;
pub mod rt_loop;
pub mod rt_thread;
pub mod safety;
pub mod sim;
pub mod six_axis;
pub mod summary;
pub mod valii_link;

pub use error::ControlError;
pub use six_axis::{ControlCore, CoreStatus, Law, WorldCorrection};
