//! The command channel (`<prefix>/commands`, an iceoryx2 request-response service): the
//! supervisor serves it, and every operator command is a client of it: `servo status`,
//! `servo restart vision`, `servo stop`, `servo arm`, `servo disarm` (and, later, the live page's
//! buttons and a remote bridge). One place checks each command's preconditions and writes one
//! audit line per command: when, who, what, and the answer.
//!
//! Not in the control process: the supervisor answers from its own loop, the real-time thread
//! never sees the channel.

use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use servo_messages::{CommandKind, CommandReplyV1, CommandV1, StatusV1, TextV1, ipc as sipc};

type Srv = Server<ipc::Service, CommandV1, (), CommandReplyV1, ()>;
type Req = ActiveRequest<ipc::Service, CommandV1, (), CommandReplyV1, ()>;

/// The supervisor's end: waiting commands, answered one by one.
pub struct CommandServer {
    _node: Node<ipc::Service>,
    server: Srv,
    audit: std::fs::File,
}

impl std::fmt::Debug for CommandServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CommandServer").finish_non_exhaustive()
    }
}

/// One command received, to be answered with [`CommandServer::answer`].
pub struct Incoming {
    req: Req,
    /// `None` for a code this supervisor does not know (a newer client).
    pub kind: Option<CommandKind>,
    pub command: CommandV1,
}

impl std::fmt::Debug for Incoming {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Incoming")
            .field("kind", &self.kind)
            .field("command", &self.command)
            .finish_non_exhaustive()
    }
}

impl CommandServer {
    /// Serves `<prefix>/commands`, appending the audit lines to `audit_log`.
    pub fn open(prefix: &str, audit_log: &Path) -> anyhow::Result<Self> {
        let node = sipc::node("supervisor-commands")?;
        let server = sipc::commands(&node, prefix)?
            .server_builder()
            .create()
            .map_err(|e| {
                sipc::IpcError::new(
                    &sipc::service_name(prefix, sipc::names::COMMANDS),
                    "cannot serve (is another supervisor running with this prefix?)",
                    e,
                )
            })?;
        let audit = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(audit_log)
            .with_context(|| format!("opening the audit log {}", audit_log.display()))?;
        Ok(Self {
            _node: node,
            server,
            audit,
        })
    }

    /// The next waiting command, if any (never blocks).
    pub fn receive(&self) -> anyhow::Result<Option<Incoming>> {
        let Some(req) = self
            .server
            .receive()
            .map_err(|e| anyhow::anyhow!("command channel: {e:?}"))?
        else {
            return Ok(None);
        };
        let command = *req.payload();
        Ok(Some(Incoming {
            kind: CommandKind::from_code(command.kind),
            command,
            req,
        }))
    }

    /// Answers `incoming` and writes its audit line. A client that gave up waiting loses the
    /// answer; the line is written all the same.
    pub fn answer(
        &mut self,
        incoming: Incoming,
        accepted: bool,
        message: &str,
        status: StatusV1,
    ) -> anyhow::Result<()> {
        let c = &incoming.command;
        let what = incoming.kind.map_or_else(
            || format!("unknown command {}", c.kind),
            |k| k.word().into(),
        );
        let when = humantime::format_rfc3339_millis(std::time::SystemTime::now());
        writeln!(
            self.audit,
            "{when} uid={} pid={} who={:?} command={what} answer={} {:?}",
            c.uid,
            c.pid,
            c.who.as_str(),
            if accepted { "accepted" } else { "refused" },
            message
        )
        .context("writing the audit log")?;
        let reply = CommandReplyV1 {
            accepted: u32::from(accepted),
            message: TextV1::new(message),
            status,
        };
        // A client that timed out is gone: its answer has nowhere to go.
        let _ = incoming.req.send_copy(reply);
        Ok(())
    }
}

/// Sends `kind` to the supervisor of `prefix` and waits up to `timeout` for its answer.
pub fn send(
    prefix: &str,
    kind: CommandKind,
    who: &str,
    timeout: Duration,
) -> anyhow::Result<CommandReplyV1> {
    let node = sipc::node("servo-command")?;
    let svc = sipc::commands(&node, prefix)?;
    let client = svc
        .client_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("command channel {prefix}/commands: {e:?}"))?;
    // SAFETY: getuid(2) cannot fail.
    let uid = unsafe { libc::getuid() };
    let command = CommandV1 {
        kind: kind as u32,
        uid,
        pid: std::process::id(),
        who: TextV1::new(who),
    };
    let start = Instant::now();
    let until = start + timeout;
    let mut server_seen = false;
    // The server may not be connected yet: a request sent before it is seen is lost, so send
    // again until one is answered. With no server at all for a second, nothing is running.
    while Instant::now() < until {
        let pending = client
            .send_copy(command)
            .map_err(|e| anyhow::anyhow!("sending {}: {e:?}", kind.word()))?;
        server_seen |= pending.number_of_server_connections() > 0;
        if !server_seen && start.elapsed() > Duration::from_secs(1) {
            break;
        }
        let sent = Instant::now();
        while sent.elapsed() < Duration::from_millis(500) && Instant::now() < until {
            if let Some(r) = pending
                .receive()
                .map_err(|e| anyhow::anyhow!("waiting for the answer: {e:?}"))?
            {
                return Ok(*r.payload());
            }
            if pending.number_of_server_connections() == 0 {
                break;
            }
            std::thread::park_timeout(Duration::from_millis(5));
        }
        std::thread::park_timeout(Duration::from_millis(50));
    }
    if !server_seen {
        bail!(
            "no running system serves {prefix}/commands (is `servo up` or `servo demo` running with this configuration?)"
        );
    }
    bail!(
        "the system on {prefix}/commands did not answer within {:.0} s",
        timeout.as_secs_f64()
    )
}
