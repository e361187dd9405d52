//! `servo calib`: camera intrinsics from images of the dot grid, and the hand-eye transform
//! from pairs of gripper and target poses, both with OpenCV (calibrateCamera,
//! calibrateHandEye), the dots found by our own extraction (servo-vision).

mod collect;
mod hand_eye;
mod intrinsics;

use std::process::ExitCode;

use clap::Subcommand;

#[derive(Debug, Subcommand)]
pub enum CalibCmd {
    /// Intrinsics and distortion from images of the dot grid (writes an OpenCV camera YAML).
    Intrinsics(intrinsics::IntrinsicsArgs),
    /// The camera-to-gripper transform from pairs of gripper poses and target poses.
    HandEye(hand_eye::HandEyeArgs),
}

pub fn run(cmd: CalibCmd) -> anyhow::Result<ExitCode> {
    match cmd {
        CalibCmd::Intrinsics(a) => intrinsics::run(a),
        CalibCmd::HandEye(a) => hand_eye::run(a),
    }
}
