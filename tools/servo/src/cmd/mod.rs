//! One module per subcommand of `servo`.

pub mod bench;
pub mod calib;
pub mod camera;
pub mod config;
pub mod demo;
pub mod design;
pub mod grab;
pub mod jitter;
pub mod link;
pub mod live;
pub mod ops;
pub mod pose;
pub mod record;
pub mod remote;
pub mod report;
pub mod rt_check;
pub mod simulate;
pub mod soak;
pub mod view;
