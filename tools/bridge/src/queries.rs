//! What the bridge answers: `info` (the cell), `status` (asked of the supervisor over the
//! command channel, as `servo status` does), and `command/<kind>`, refused unless
//! `bridge.allow_commands`; an allowed command goes through the supervisor's command channel,
//! which carries it out and writes it to its audit log as any local command.

use std::time::Duration;

use servo_messages::CommandKind;
use servo_remote::{CellInfo, CommandAnswer, keys};
use servo_supervisor::{commands, status::SystemStatus};
use zenoh::{
    Session, Wait,
    bytes::Encoding,
    handlers::FifoChannelHandler,
    query::{Query, Queryable},
};

/// How long the supervisor has to answer.
const SUPERVISOR_TIMEOUT: Duration = Duration::from_secs(3);

type Q = Queryable<FifoChannelHandler<Query>>;

/// The bridge's queryables.
pub struct Answers {
    info: CellInfo,
    allow_commands: bool,
    info_q: Q,
    status_q: Q,
    command_q: Q,
}

fn declare(s: &Session, key: String) -> anyhow::Result<Q> {
    s.declare_queryable(key.clone())
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring the queryable {key}: {e}"))
}

/// The command of a key leaf (`arm`, `disarm`, `restart-vision`, `stop`).
pub fn command_kind(leaf: &str) -> Option<CommandKind> {
    Some(match leaf {
        "arm" => CommandKind::Arm,
        "disarm" => CommandKind::Disarm,
        "restart-vision" => CommandKind::RestartVision,
        "stop" => CommandKind::Stop,
        _ => return None,
    })
}

fn reply_json<T: serde::Serialize>(q: &Query, key: &str, value: &T) {
    let bytes = serde_json::to_vec(value).unwrap_or_default();
    if let Err(e) = q
        .reply(key, bytes)
        .encoding(Encoding::APPLICATION_JSON)
        .wait()
    {
        eprintln!("servo-bridge: answering {key}: {e}");
    }
}

fn refuse(q: &Query, why: &str) {
    if let Err(e) = q.reply_err(why.to_string()).wait() {
        eprintln!("servo-bridge: refusing {}: {e}", q.key_expr());
    }
}

impl Answers {
    pub fn declare(s: &Session, info: CellInfo, allow_commands: bool) -> anyhow::Result<Self> {
        let cell = info.cell.clone();
        Ok(Self {
            info_q: declare(s, keys::of(&cell, "info"))?,
            status_q: declare(s, keys::of(&cell, "status"))?,
            command_q: declare(s, keys::of(&cell, "command/*"))?,
            info,
            allow_commands,
        })
    }

    /// Answers what has come in; false when nothing had.
    pub fn serve(&self, prefix: &str) -> bool {
        let cell = &self.info.cell;
        let mut served = false;
        while let Ok(Some(q)) = self.info_q.try_recv() {
            reply_json(&q, &keys::of(cell, "info"), &self.info);
            served = true;
        }
        while let Ok(Some(q)) = self.status_q.try_recv() {
            match servo_supervisor::status::query(prefix, "bridge", SUPERVISOR_TIMEOUT) {
                Ok(s) => reply_json::<SystemStatus>(&q, &keys::of(cell, "status"), &s),
                Err(e) => refuse(
                    &q,
                    &format!("cell {cell}: the supervisor did not answer: {e:#}"),
                ),
            }
            served = true;
        }
        while let Ok(Some(q)) = self.command_q.try_recv() {
            self.command(&q, prefix);
            served = true;
        }
        served
    }

    fn command(&self, q: &Query, prefix: &str) {
        let cell = &self.info.cell;
        let key = q.key_expr().as_str().to_string();
        let leaf = key.rsplit('/').next().unwrap_or_default();
        let Some(kind) = command_kind(leaf) else {
            refuse(
                q,
                &format!("{key}: name one command ({})", keys::COMMANDS.join(", ")),
            );
            return;
        };
        if !self.allow_commands {
            refuse(
                q,
                &format!(
                    "cell {cell} is read-only from other machines (bridge.allow_commands = false)"
                ),
            );
            return;
        }
        let answer = match commands::send(
            prefix,
            kind,
            "remote desk via servo-bridge",
            SUPERVISOR_TIMEOUT,
        ) {
            Ok(r) => CommandAnswer {
                accepted: r.accepted != 0,
                message: r.message.as_str().to_string(),
            },
            Err(e) => CommandAnswer {
                accepted: false,
                message: format!("the supervisor did not answer: {e:#}"),
            },
        };
        reply_json(q, &keys::command(cell, leaf), &answer);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_command_key_has_its_kind() {
        for k in keys::COMMANDS {
            assert!(command_kind(k).is_some(), "{k}");
        }
        assert!(command_kind("status").is_none());
        assert!(command_kind("*").is_none());
    }
}
