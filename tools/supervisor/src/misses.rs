//! Who made each reply miss: the simulator's per-tick record (`valii-sim-ticks.csv`) joined with
//! control's `telemetry.csv` (see `servo_report::misses` for the rules), for `servo demo` and
//! `servo soak`. On a real VAL II there is no simulator record, and nothing is attributed.

use std::path::Path;

use servo_config::SystemConfig;
use servo_report::{Attribution, MissCounts};

use crate::supervisor::SIM_TICKS_FILE;

/// The run's misses, attributed, when the simulator wrote its record; `Ok(None)` otherwise.
pub fn attribute_run(
    out: &Path,
    cfg: &SystemConfig,
) -> anyhow::Result<Option<(Vec<Attribution>, MissCounts)>> {
    let sim_path = out.join(SIM_TICKS_FILE);
    if !sim_path.exists() {
        return Ok(None);
    }
    let sim = servo_report::read_sim_ticks(&sim_path)?;
    let host = servo_report::read_telemetry(&out.join("telemetry.csv"))?;
    let reply_wire_ns = if cfg.simulator.model_wire_time {
        servo_link::wire::byte_time_ns(cfg.link.profile.baud, servo_link::wire::DATA_FRAME_BYTES)
    } else {
        0
    };
    let a = servo_report::attribute(&sim, &host, reply_wire_ns);
    let counts = MissCounts::of(&a);
    Ok(Some((a, counts)))
}
