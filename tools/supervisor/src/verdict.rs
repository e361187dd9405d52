//! Whether a run did what it was asked, and if not, why, in the operator's words: the first
//! line of the terminal summary, `report.json`'s `failure`, and the exit status of `servo demo`,
//! `servo soak` and `servo up`.
//!
//! A run fails when ALTER ended other than by the host's own end (the controller's ALT_ERR, its
//! own end, the link lost for good), when control or the simulator exited before the run's end,
//! when camera or vision could not start or could not be kept up, or when a run that expected
//! poses had none. The reason names the controller's code and the tick, or the process and its
//! own last error line.

use servo_config::link::Robot;
use servo_report::{ALTER_LOST_CODE, EndedBy, RunReport};

use crate::{Exit, run::Run};

/// The words for the VAL II's ALT_ERR codes.
pub fn alt_err_meaning(code: u16) -> &'static str {
    match code {
        1 => "deadline: replies missed in a row",
        2 => "workspace or joint limit",
        3 => "protocol error",
        4 => "link lost",
        _ => "an unknown code",
    }
}

/// How ALTER ended, when not by the host: `None` when the host ended it (or nothing is known).
fn alter_reason(report: &RunReport, robot: Robot) -> Option<String> {
    let at = report
        .alter_ticks
        .map_or(String::new(), |t| format!(" at tick {t}"));
    let who = robot.controller();
    match (report.alter_ended_by?, report.alter_end_code.unwrap_or(0)) {
        (EndedBy::Host, _) => None,
        (EndedBy::Controller, _) => Some(format!("ALTER ended by {who} on its own{at}")),
        (EndedBy::Error, ALTER_LOST_CODE) => Some(format!(
            "the link to {who} was lost for good{at}: no request within the silence limit"
        )),
        (EndedBy::Error, code) if robot == Robot::Valii => Some(format!(
            "ALTER ended by the VAL II: ALT_ERR {code}, {}{}",
            alt_err_meaning(code),
            if at.is_empty() {
                String::new()
            } else {
                format!(",{at}")
            }
        )),
        (EndedBy::Error, code) => Some(format!("ALTER ended by {who} (code {code}){at}")),
    }
}

/// Why `run` (its report `report`) did not do what it was asked; `None` when it did.
pub fn failure(run: &Run, report: &RunReport) -> Option<String> {
    let robot = run.cfg.link.robot;
    let own_words = |why: String| match &run.failure_line {
        Some(line) => format!("{why}; it said: {line}"),
        None => why,
    };
    if let Some(e) = &run.failure {
        match e {
            Exit::CannotStart { .. } | Exit::NotKeptUp { .. } => {
                return Some(own_words(e.to_string()));
            }
            _ => {}
        }
    }
    if let Some(why) = alter_reason(report, robot) {
        return Some(why);
    }
    if let Some(e) = &run.failure {
        let early = format!("{e} {:.1} s into the run", run.duration_s);
        // Control's own error explains an exit that did not come from ALTER's end.
        return Some(if e.how() == "exit code 0" {
            early
        } else {
            own_words(early)
        });
    }
    if report.alter_ended_by.is_none() {
        return Some("control left no summary: how ALTER ended is not known".to_string());
    }
    if run.mode == crate::Mode::Demo && report.pose_samples == 0 {
        return Some(
            "no pose samples in the whole run: vision published none (see vision.log)".to_string(),
        );
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(by: Option<EndedBy>, code: u16) -> RunReport {
        RunReport {
            alter_ended_by: by,
            alter_end_code: Some(code),
            alter_ticks: Some(1714),
            ..RunReport::default()
        }
    }

    #[test]
    fn alter_ended_by_the_controller_is_named_with_its_code_and_tick() {
        assert_eq!(
            alter_reason(&report(Some(EndedBy::Error), 2), Robot::Valii).as_deref(),
            Some("ALTER ended by the VAL II: ALT_ERR 2, workspace or joint limit, at tick 1714")
        );
        assert_eq!(
            alter_reason(
                &report(Some(EndedBy::Error), ALTER_LOST_CODE),
                Robot::KukaRsi
            )
            .as_deref(),
            Some(
                "the link to the KUKA controller (RSI) was lost for good at tick 1714: no request within the silence limit"
            )
        );
        assert_eq!(
            alter_reason(&report(Some(EndedBy::Controller), 0), Robot::Valii).as_deref(),
            Some("ALTER ended by the VAL II on its own at tick 1714")
        );
        assert_eq!(
            alter_reason(&report(Some(EndedBy::Host), 0), Robot::Valii),
            None
        );
        assert_eq!(alter_reason(&report(None, 0), Robot::Valii), None);
    }
}
