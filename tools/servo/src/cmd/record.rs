//! `servo record --remote ENDPOINT [--cell NAME] --out FILE.mcap`: a remote cell's MCAP, written
//! on this machine from what its bridge publishes (telemetry, the gripper's transform, poses,
//! link counters), in the same channels and schemas as a local `--record`. Times are the cell's,
//! moved to the wall clock by its bridge's own stamps. Frames are not recorded: a bridge sends
//! downscaled JPEGs at most, and a local `--record` on the cell keeps the real ones.

use std::{
    path::PathBuf,
    process::ExitCode,
    sync::atomic::Ordering,
    time::{Duration, Instant},
};

use clap::Args;
use servo_messages::{ControlTelemetryV1, LinkCountersV1, PoseSampleV1, RobotStateV1};
use servo_remote::{Desk, Sent, desk::Stream};
use servo_view::{record::Recorder, tap::Sink};

#[derive(Debug, Args)]
pub struct RecordArgs {
    /// The cell's bridge or a Zenoh router (`tcp/HOST:PORT`; repeatable).
    #[arg(long, value_name = "ENDPOINT", required = true)]
    pub remote: Vec<String>,
    /// The cell (its key name, `system.name` or `system.service_prefix`); needed when several
    /// are up.
    #[arg(long)]
    pub cell: Option<String>,
    /// A Zenoh configuration file to start from (TLS certificates, credentials).
    #[arg(long)]
    pub zenoh_config: Option<String>,
    /// The MCAP file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Seconds to record (0: until Ctrl-C).
    #[arg(long, default_value_t = 0.0)]
    pub duration_s: f64,
    /// How long to wait for the cell to answer, seconds.
    #[arg(long, default_value_t = 5.0)]
    pub wait_s: f64,
}

/// Records of each stream taken.
#[derive(Debug, Default)]
struct Counts {
    telemetry: u64,
    poses: u64,
    link: u64,
    robot: u64,
    unreadable: u64,
}

/// Takes what `stream` holds, decoded, into `f`; counts what could not be read.
fn drain<T: serde::de::DeserializeOwned>(
    stream: &Stream,
    unreadable: &mut u64,
    mut f: impl FnMut(Sent<T>),
) -> u64 {
    let mut n = 0;
    while let Ok(Some(s)) = stream.try_recv() {
        match Sent::<T>::from_json(s.key_expr().as_str(), &s.payload().to_bytes()) {
            Ok(r) => {
                f(r);
                n += 1;
            }
            Err(e) => {
                if *unreadable == 0 {
                    eprintln!("servo record: {e:#}");
                }
                *unreadable += 1;
            }
        }
    }
    n
}

pub fn run(a: RecordArgs) -> anyhow::Result<ExitCode> {
    let stop = super::stop_flag()?;
    let wait = Duration::from_secs_f64(a.wait_s.max(0.1));
    let desk = Desk::connect(&a.remote, a.zenoh_config.as_deref())?;
    let cell = desk.pick_cell(a.cell.as_deref(), wait)?;
    let info = desk.info(&cell, wait)?;
    let telemetry = desk.subscribe(&cell, "telemetry")?;
    let poses = desk.subscribe(&cell, "poses")?;
    let link = desk.subscribe(&cell, "link")?;
    let robot = desk.subscribe(&cell, "robot_state")?;
    // The cell's clock offset, from the first record's bridge stamps.
    let Some(first) = servo_remote::desk::next::<ControlTelemetryV1>(&telemetry, wait)? else {
        anyhow::bail!(
            "cell {cell} sent no telemetry within {:.0} s (is it running?)",
            a.wait_s
        );
    };
    let offset = first.unix_ns.saturating_sub(first.mono_ns);
    let mut rec = Recorder::create_with_offset(&a.out, 1.0, 80, Some(offset))?;
    eprintln!(
        "servo record: cell {cell} ({}, {}) to {}",
        info.name,
        info.host,
        a.out.display()
    );
    rec.telemetry(&first.data);
    let mut c = Counts {
        telemetry: 1,
        ..Counts::default()
    };
    let until =
        (a.duration_s > 0.0).then(|| Instant::now() + Duration::from_secs_f64(a.duration_s));
    while !stop.load(Ordering::Relaxed) && until.is_none_or(|u| Instant::now() < u) {
        let mut u = 0;
        let n = drain::<ControlTelemetryV1>(&telemetry, &mut u, |r| rec.telemetry(&r.data));
        c.telemetry += n;
        let p = drain::<PoseSampleV1>(&poses, &mut u, |r| rec.pose(&r.data));
        c.poses += p;
        let l = drain::<LinkCountersV1>(&link, &mut u, |r| rec.link(&r.data));
        c.link += l;
        let r = drain::<RobotStateV1>(&robot, &mut u, |r| rec.robot(&r.data));
        c.robot += r;
        c.unreadable += u;
        if n + p + l + r == 0 {
            std::thread::park_timeout(Duration::from_millis(2));
        }
    }
    rec.finish();
    println!(
        "servo record: {} telemetry records, {} poses, {} link counters, {} arm states{}",
        c.telemetry,
        c.poses,
        c.link,
        c.robot,
        if c.unreadable > 0 {
            format!(", {} unreadable", c.unreadable)
        } else {
            String::new()
        }
    );
    Ok(ExitCode::SUCCESS)
}
