//! One module per subcommand of `servo`.

pub mod config;
pub mod design;
pub mod jitter;
pub mod report;
pub mod rt_check;
pub mod calib;
pub mod link;
pub mod pose;
pub mod simulate;
