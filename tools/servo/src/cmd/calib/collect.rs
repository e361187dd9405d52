//! `servo calib hand-eye --collect N`: gathers the pose pairs from a running system: the arm's
//! gripper pose (W_H_G) and the vision's target pose (`<prefix>/poses`, C_H_O) of the same
//! moment. The arm's pose is the controller's own where control reads it (`<prefix>/arm_pose`,
//! its WHERE readings, one every `link.where_period_s`: the only source on a real VAL II), and
//! otherwise the simulator's measured pose (`<prefix>/robot_state`, every tick). A pair is taken when a good pose sample's
//! capture time has robot states on both sides within `--max-skew-ms` that agree (the arm is
//! still), and the arm has moved at least `--min-move-mm` or turned `--min-turn-deg` since the
//! last pair: move the arm between stations and hold it a moment at each.

use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use nalgebra::Isometry3;
use servo_messages::{PoseSampleV1, RobotStateV1, ipc};

/// Readings of the controller are a period apart: the pose sample must lie between two that
/// agree, this far at most from each.
const CONTROLLER_SKEW_NS: u64 = 1_500_000_000;

/// How pairs are chosen.
#[derive(Debug, Clone)]
pub struct CollectOptions {
    pub pairs: usize,
    pub prefix: String,
    pub timeout: Duration,
    pub max_skew_ns: u64,
    pub still_mm: f64,
    pub min_move_mm: f64,
    pub min_turn_deg: f64,
}

/// (B_H_G, C_H_O) pairs from the running system.
pub fn collect(o: &CollectOptions) -> anyhow::Result<Vec<(Isometry3<f64>, Isometry3<f64>)>> {
    let node = ipc::node("calib-collect")?;
    let e = |what: &'static str| move |err| ipc::IpcError::new(&o.prefix, what, err);
    let robot = ipc::robot_state(&node, &o.prefix)?
        .subscriber_builder()
        .create()
        .map_err(e("robot state subscriber"))?;
    let readings = ipc::arm_pose(&node, &o.prefix)?
        .subscriber_builder()
        .create()
        .map_err(e("arm pose subscriber"))?;
    let mut from_controller = false;
    let poses = ipc::poses(&node, &o.prefix)?
        .subscriber_builder()
        .create()
        .map_err(e("pose subscriber"))?;
    // Vision announces each pose sample; robot states come every tick (28 ms) unannounced, so
    // the wait is at most about a tick.
    let pose_events = ipc::listener(&node, &o.prefix, ipc::names::POSES)?;
    let mut states: std::collections::VecDeque<RobotStateV1> =
        std::collections::VecDeque::with_capacity(256);
    let mut waiting: Vec<PoseSampleV1> = Vec::new();
    let mut pairs: Vec<(Isometry3<f64>, Isometry3<f64>)> = Vec::new();
    let (mut seen_states, mut seen_poses) = (0u64, 0u64);
    let start = Instant::now();
    while pairs.len() < o.pairs {
        if start.elapsed() > o.timeout {
            bail!(
                "{} of {} pairs after {:.0} s ({} robot states and {} good pose samples seen on `{}`): is the system running, the target in view, the arm moved between stations?",
                pairs.len(),
                o.pairs,
                o.timeout.as_secs_f64(),
                seen_states,
                seen_poses,
                o.prefix
            );
        }
        let mut got = false;
        while let Some(r) = readings
            .receive()
            .map_err(|err| ipc::IpcError::new(&o.prefix, "arm pose receive", err))?
        {
            if !from_controller {
                // From now on only the controller's readings: the two sources are not mixed.
                from_controller = true;
                states.clear();
                eprintln!("the arm's pose: the controller's WHERE readings");
            }
            seen_states += 1;
            if states.len() == states.capacity() {
                states.pop_front();
            }
            states.push_back(RobotStateV1 {
                tick: r.tick,
                time_ns: r.time_ns,
                measured: r.w_h_g,
                commanded: r.w_h_g,
                ..Default::default()
            });
            got = true;
        }
        while let Some(s) = robot
            .receive()
            .map_err(|err| ipc::IpcError::new(&o.prefix, "robot state receive", err))?
        {
            if from_controller {
                continue;
            }
            seen_states += 1;
            if states.len() == states.capacity() {
                states.pop_front();
            }
            states.push_back(*s);
            got = true;
        }
        while let Some(p) = poses
            .receive()
            .map_err(|err| ipc::IpcError::new(&o.prefix, "pose receive", err))?
        {
            if p.is_ok() {
                seen_poses += 1;
                waiting.push(*p);
            }
            got = true;
        }
        // A pose sample is decided once a robot state later than its capture has arrived.
        let newest = states.back().map_or(0, |s| s.time_ns);
        let mut keep = Vec::new();
        for p in waiting.drain(..) {
            if newest < p.capture_ns {
                keep.push(p);
                continue;
            }
            let before = states.iter().rev().find(|s| s.time_ns <= p.capture_ns);
            let after = states.iter().find(|s| s.time_ns >= p.capture_ns);
            let (Some(b), Some(a)) = (before, after) else {
                continue;
            };
            let skew = if from_controller {
                CONTROLLER_SKEW_NS.max(o.max_skew_ns)
            } else {
                o.max_skew_ns
            };
            if p.capture_ns - b.time_ns > skew || a.time_ns - p.capture_ns > skew {
                continue;
            }
            let (gb, ga) = (b.measured.to_transform(), a.measured.to_transform());
            if (gb.translation.vector - ga.translation.vector).norm() * 1000.0 > o.still_mm {
                continue; // moving: the pose and the image may not be of the same place
            }
            let far_enough = pairs.last().is_none_or(|(last, _)| {
                (last.translation.vector - gb.translation.vector).norm() * 1000.0 >= o.min_move_mm
                    || last.rotation.angle_to(&gb.rotation).to_degrees() >= o.min_turn_deg
            });
            if far_enough {
                pairs.push((gb, p.c_h_o.to_transform()));
                eprintln!(
                    "pair {}/{}: robot tick {}, pose of frame {}",
                    pairs.len(),
                    o.pairs,
                    b.tick,
                    p.frame_sequence
                );
            }
        }
        waiting = keep;
        if !got {
            ipc::wait(&pose_events, Duration::from_millis(30))?;
        }
    }
    Ok(pairs)
}

/// Writes the pairs in the pose-file format the calibration reads.
pub fn write_pairs(
    pairs: &[(Isometry3<f64>, Isometry3<f64>)],
    robot: &std::path::Path,
    camera: &std::path::Path,
) -> anyhow::Result<()> {
    let line = |x: &Isometry3<f64>| {
        let (t, r) = (x.translation.vector, x.rotation.scaled_axis());
        format!(
            "{:.9} {:.9} {:.9} {:.9} {:.9} {:.9}\n",
            t.x, t.y, t.z, r.x, r.y, r.z
        )
    };
    let mut rs = String::from(
        "# gripper in base (W_H_G, measured), collected by servo calib hand-eye --collect\n",
    );
    let mut cs =
        String::from("# target in camera (C_H_O), collected by servo calib hand-eye --collect\n");
    for (g, c) in pairs {
        rs.push_str(&line(g));
        cs.push_str(&line(c));
    }
    std::fs::write(robot, rs).with_context(|| format!("writing {}", robot.display()))?;
    std::fs::write(camera, cs).with_context(|| format!("writing {}", camera.display()))
}
