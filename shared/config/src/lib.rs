//! The one TOML file that describes the whole system: processes, cores and priorities, camera,
//! target, vision, controller, robot link, simulator, safety limits and logging.
//!
//! Every section rejects unknown keys and validates its values; an error names the dotted key
//! (`processes.control.priority`) and says what was expected. The configuration of the
//! simulated system is embedded in the binary ([`DEFAULT_TOML`]) and is what every command uses
//! when no file is given.
//!
//! Each section lives in its own module, owned by the part of the system that reads it.

pub mod bridge;
pub mod camera;
pub mod control;
pub mod error;
pub mod link;
pub mod logging;
pub mod migrate;
pub mod pose;
pub mod processes;
pub mod safety;
pub mod scenario;
pub mod simulator;
pub mod target;
pub mod validate;
pub mod view;
pub mod vision;

use std::path::Path;

use serde::{Deserialize, Serialize};

pub use error::{ConfigError, Issue};
pub use validate::Validate;

/// The embedded configuration of the simulated system (`config/default.toml`).
pub const DEFAULT_TOML: &str = include_str!("../../../config/default.toml");

/// A starting point for a real PUMA 560 and VAL II (`config/real.toml`,
/// `servo config default --real`).
pub const REAL_TOML: &str = include_str!("../../../config/real.toml");

/// The whole system, as one TOML file describes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SystemConfig {
    /// Names and global settings.
    #[serde(default)]
    pub system: SystemSection,
    /// Which processes run, on which cores, at which priorities.
    #[serde(default)]
    pub processes: processes::Processes,
    /// The camera: intrinsics as vision and control are told them, and the frame source.
    pub camera: camera::CameraSection,
    /// The dot-grid target.
    pub target: target::TargetSpec,
    /// Dot extraction and pose estimation.
    #[serde(default)]
    pub vision: vision::VisionSection,
    /// The control law and the pose chain (desired pose, hand-eye transform).
    #[serde(default)]
    pub control: control::ControlSection,
    /// Limits the control process enforces before anything reaches the arm.
    #[serde(default)]
    pub safety: safety::SafetySection,
    /// The serial ALTER link: port and the (reconstructed) protocol profile.
    #[serde(default)]
    pub link: link::LinkSection,
    /// The simulated VAL II and arm (`valii-sim`).
    #[serde(default)]
    pub simulator: simulator::SimulatorSection,
    /// The object's own motion and the desired-pose program of a run.
    #[serde(default)]
    pub scenario: scenario::ScenarioSection,
    /// Where logs and histograms go.
    #[serde(default)]
    pub logging: logging::LoggingSection,
    /// The operator's live page.
    #[serde(default)]
    pub view: view::ViewSection,
    /// What `--record FILE.mcap` writes.
    #[serde(default)]
    pub record: view::RecordSection,
    /// The cell seen from other machines over Zenoh (off by default).
    #[serde(default)]
    pub bridge: bridge::BridgeSection,
}

/// Global settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SystemSection {
    /// Prefix of every iceoryx2 service name (`<prefix>/frames`, `<prefix>/poses`, ...).
    pub service_prefix: String,
    /// A human name for this installation, shown in reports.
    pub name: String,
}

impl Default for SystemSection {
    fn default() -> Self {
        Self {
            service_prefix: "servo".into(),
            name: "simulated PUMA 560".into(),
        }
    }
}

impl Validate for SystemSection {
    fn validate(&self, key: &str, issues: &mut Vec<Issue>) {
        let p = &self.service_prefix;
        if p.is_empty()
            || p.len() > 64
            || !p
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            issues.push(Issue::new(
                format!("{key}.service_prefix"),
                format!("expected 1 to 64 characters of [A-Za-z0-9_-], got {p:?}"),
            ));
        }
    }
}

impl SystemConfig {
    /// Parses and validates a TOML text; `origin` names it in errors (a path, or "embedded").
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        // Keys renamed in this release still work, with a warning.
        let migrated = migrate::apply_text(text).map_err(|e| ConfigError::Invalid {
            origin: origin.to_string(),
            issues: vec![Issue::new(
                match &e {
                    migrate::MigrateError::Both(r) => r.old.to_string(),
                    migrate::MigrateError::NotATable { key } => key.clone(),
                },
                e.to_string(),
            )],
        })?;
        let text = match &migrated {
            Some((new_text, renames)) => {
                for r in renames {
                    eprintln!(
                        "warning: {origin}: `{}` is now `{}` (renamed in {}); the old name works in this release only: run `servo config migrate {origin}`",
                        r.old, r.new, r.release
                    );
                }
                new_text.as_str()
            }
            None => text,
        };
        let de = toml::Deserializer::parse(text)
            .map_err(|e| ConfigError::parse(origin, "", &e, text))?;
        let cfg: SystemConfig = serde_path_to_error::deserialize(de).map_err(|e| {
            let key = e.path().to_string();
            ConfigError::parse(origin, &key, e.inner(), text)
        })?;
        let mut issues = Vec::new();
        cfg.validate("", &mut issues);
        if issues.is_empty() {
            Ok(cfg)
        } else {
            Err(ConfigError::Invalid {
                origin: origin.to_string(),
                issues,
            })
        }
    }

    /// Reads, parses and validates a file.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// The embedded configuration of the simulated system.
    pub fn embedded() -> Self {
        // The embedded text is checked by a unit test and by `servo config check`; a failure
        // here is a build defect, not an input error.
        Self::from_toml_str(DEFAULT_TOML, "embedded default")
            .unwrap_or_else(|e| panic!("embedded default configuration is invalid: {e}"))
    }

    /// A file when given, the embedded default otherwise.
    pub fn load(path: Option<&Path>) -> Result<Self, ConfigError> {
        match path {
            Some(p) => Self::from_file(p),
            None => Ok(Self::embedded()),
        }
    }

    /// The resolved configuration as TOML (every default filled in).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_else(|e| format!("# cannot print: {e}\n"))
    }

    /// The full name of one iceoryx2 service, `<prefix>/<leaf>`.
    pub fn service_name(&self, leaf: &str) -> String {
        format!("{}/{}", self.system.service_prefix, leaf)
    }
}

impl Validate for SystemConfig {
    fn validate(&self, _key: &str, issues: &mut Vec<Issue>) {
        self.system.validate("system", issues);
        self.processes.validate("processes", issues);
        self.camera.validate("camera", issues);
        self.target.validate("target", issues);
        self.vision.validate("vision", issues);
        self.control.validate("control", issues);
        self.safety.validate("safety", issues);
        self.link.validate("link", issues);
        self.simulator.validate("simulator", issues);
        self.scenario.validate("scenario", issues);
        self.logging.validate("logging", issues);
        self.view.validate("view", issues);
        self.record.validate("record", issues);
        self.bridge.validate("bridge", issues);
        self.validate_across(issues);
    }
}

impl SystemConfig {
    /// A real serial port rather than the simulator.
    pub fn real_port(&self) -> bool {
        self.link.port.is_real()
    }

    /// The control loop's tick, milliseconds: the backend's (`link.profile.tick_ms` for the
    /// VAL II, `link.rsi.cycle_ms` for KUKA RSI, `link.egm.cycle_ms` for ABB EGM).
    pub fn tick_ms(&self) -> f64 {
        self.link.tick_ms()
    }

    /// The safety limits per tick of the backend's tick: `[safety]` is stated per tick of
    /// `link.profile.tick_ms`, converted to the same speeds and accelerations
    /// ([`safety::SafetySection::for_tick`]). For the VAL II, `[safety]` itself.
    pub fn tick_safety(&self) -> safety::SafetySection {
        match self.link.robot {
            link::Robot::Valii => self.safety.clone(),
            link::Robot::KukaRsi | link::Robot::AbbEgm => self
                .safety
                .for_tick(self.link.profile.tick_ms, self.tick_ms()),
        }
    }

    /// The checks that span two sections.
    fn validate_across(&self, issues: &mut Vec<Issue>) {
        // The host's own totals must not promise more than the controller allows: its limit
        // would end ALTER where ours should have held.
        let (s, p) = (&self.safety, &self.link.profile);
        // The UDP backends' own cycle and rate limits.
        let udp = match self.link.robot {
            link::Robot::Valii => None,
            link::Robot::KukaRsi => Some((
                "kuka-rsi",
                self.link.rsi.cycle_ms,
                self.link.rsi.max_mm_per_s,
                self.link.rsi.max_deg_per_s,
                "link.rsi",
                "RSI controller's rate limit",
            )),
            link::Robot::AbbEgm => Some((
                "abb-egm",
                self.link.egm.cycle_ms,
                self.link.egm.max_mm_per_s,
                self.link.egm.max_deg_per_s,
                "link.egm",
                "EGM controller's speed limit",
            )),
        };
        if let Some((robot, cycle_ms, max_mm, max_deg, section, what)) = udp {
            // The paper's designs (p, pole-placement, smith) are per 28 ms sample with the
            // paper's plant; at another cycle they would be other controllers.
            if self.control.controller != control::ControllerKind::Tracking {
                issues.push(Issue::new(
                    "control.controller",
                    format!(
                        "{:?} is designed per 28 ms ALTER sample (the paper's plant); with link.robot = \"{robot}\" ({cycle_ms} ms cycle) use \"tracking\", whose parameters are converted to the cycle",
                        self.control.controller
                    ),
                ));
            }
            // The controller's limits clip each component per second: our speeds must be
            // within them, or the arm would not go where the model says.
            let (mm_s, deg_s) = s.speeds(p.tick_ms);
            for (key, ours, theirs, unit) in [
                ("max_step_mm", mm_s, max_mm, "mm/s"),
                ("max_step_deg", deg_s, max_deg, "degrees/s"),
            ] {
                if theirs > 0.0 && ours > theirs + 1e-9 {
                    issues.push(Issue::new(
                        format!("safety.{key}"),
                        format!(
                            "{ours:.1} {unit} (per tick of link.profile.tick_ms = {} ms) is more than the {what} allows ({section}.max_{} = {theirs} {unit}); lower one or raise the other",
                            p.tick_ms,
                            if unit == "mm/s" { "mm_per_s" } else { "deg_per_s" }
                        ),
                    ));
                }
            }
        }
        for (key, ours, theirs, unit) in [
            ("max_total_mm", s.max_total_mm, p.max_total_mm, "mm"),
            ("max_total_deg", s.max_total_deg, p.max_total_deg, "degrees"),
            ("max_step_mm", s.max_step_mm, p.max_step_mm, "mm"),
            ("max_step_deg", s.max_step_deg, p.max_step_deg, "degrees"),
        ] {
            if ours > theirs {
                issues.push(Issue::new(
                    format!("safety.{key}"),
                    format!(
                        "{ours} {unit} is more than the ALTER profile allows (link.profile.{key} = {theirs} {unit}); lower it to {theirs} or less"
                    ),
                ));
            }
        }
        if self.real_port()
            && !self.scenario.desired_steps.is_empty()
            && !self.control.allow_scripted_desired
        {
            issues.push(Issue::new(
                "scenario.desired_steps",
                format!(
                    "a scripted desired-pose program ({} steps) with a real port ({}) would move the arm on its own; remove the steps, or set control.allow_scripted_desired = true",
                    self.scenario.desired_steps.len(),
                    self.link.port
                ),
            ));
        }
    }
}

#[cfg(test)]
mod tests;
