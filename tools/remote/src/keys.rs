//! The key space: everything of cell `C` is under `servo/cells/C/`.
//!
//! | key | kind | what |
//! |---|---|---|
//! | `servo/cells/C/alive` | liveliness token | the bridge of `C` is up |
//! | `servo/cells/C/info` | queryable | [`crate::CellInfo`] |
//! | `servo/cells/C/status` | queryable | the supervisor's status (`servo status --json`) |
//! | `servo/cells/C/command/K` | queryable | command `K` (`arm`, `disarm`, `restart-vision`, `stop`), refused unless allowed |
//! | `servo/cells/C/telemetry` | put | control's telemetry, rate-limited |
//! | `servo/cells/C/poses` | put | vision's pose samples |
//! | `servo/cells/C/link` | put | the host's link counters (about 1/s) |
//! | `servo/cells/C/robot_state` | put | the simulated arm's state (simulation only) |
//! | `servo/cells/C/frames_jpeg` | put | downscaled JPEG frames, when `bridge.frames_hz` > 0 |

/// The root of every cell's keys.
pub const ROOT: &str = "servo/cells";

/// The streams a bridge publishes (the leaf after the cell).
pub const STREAMS: [&str; 5] = ["telemetry", "poses", "link", "robot_state", "frames_jpeg"];

/// The commands a bridge can forward, by their key leaf.
pub const COMMANDS: [&str; 4] = ["arm", "disarm", "restart-vision", "stop"];

/// `servo/cells/<cell>/<leaf>`.
pub fn of(cell: &str, leaf: &str) -> String {
    format!("{ROOT}/{cell}/{leaf}")
}

/// The liveliness token of a cell's bridge.
pub fn alive(cell: &str) -> String {
    of(cell, "alive")
}

/// Every cell's liveliness token (for listing the cells that are up).
pub fn every_alive() -> String {
    format!("{ROOT}/*/alive")
}

/// The command queryable of `kind` (one of [`COMMANDS`]).
pub fn command(cell: &str, kind: &str) -> String {
    of(cell, &format!("command/{kind}"))
}

/// The cell a key of the space belongs to (`servo/cells/<cell>/...`).
pub fn cell_of(key: &str) -> Option<&str> {
    key.strip_prefix(ROOT)?.strip_prefix('/')?.split('/').next()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_name_the_cell() {
        assert_eq!(of("lab-1", "telemetry"), "servo/cells/lab-1/telemetry");
        assert_eq!(alive("lab-1"), "servo/cells/lab-1/alive");
        assert_eq!(command("lab-1", "arm"), "servo/cells/lab-1/command/arm");
        assert_eq!(cell_of("servo/cells/lab-1/alive"), Some("lab-1"));
        assert_eq!(cell_of("servo/cellsX/lab-1"), None);
        assert_eq!(cell_of("other/lab-1"), None);
    }
}
