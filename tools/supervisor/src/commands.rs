//! The command channel (`<prefix>/commands`, an iceoryx2 request-response service): the
//! supervisor serves it, and every operator command is a client of it: `servo status`,
//! `servo restart vision`, `servo stop`, `servo arm`, `servo disarm` (and, later, the live page's
//! buttons and a remote bridge). One place checks each command's preconditions and writes one
//! audit line per command: when, who, what, and the answer.
//!
//! Commands execute once. A client resends a command it has no answer to after 500 ms, with the
//! same [`CommandV1::id`]; the server remembers the ids of the last [`REMEMBERED`] commands it
//! answered with their first answers, and answers a repeat with that answer without carrying it
//! out again (its audit line says so). So a slow supervisor never restarts vision or arms twice
//! for one `servo restart vision` or `servo arm`.
//!
//! Not in the control process: the supervisor answers from its own loop, the real-time thread
//! never sees the channel.
//!
//! Test only: [`TEST_DELAY_ENV`] (`SERVO_TEST_COMMAND_DELAY_MS`), read once when the server
//! opens, makes it wait that long before answering each command but `status`, past the client's
//! resend time. Never set in production; unset, nothing waits.

use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use servo_messages::{CommandKind, CommandReplyV1, CommandV1, StatusV1, TextV1, ipc as sipc};

type Srv = Server<ipc::Service, CommandV1, (), CommandReplyV1, ()>;
type Req = ActiveRequest<ipc::Service, CommandV1, (), CommandReplyV1, ()>;

/// How many answered commands the server remembers (id and first answer) to answer repeats.
pub const REMEMBERED: usize = 64;

/// Test only: milliseconds the server waits before answering each command but `status`.
pub const TEST_DELAY_ENV: &str = "SERVO_TEST_COMMAND_DELAY_MS";

/// What makes a request a repeat of another: the same id from the same asker for the same
/// command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Key {
    id: u64,
    kind: u32,
    uid: u32,
    pid: u32,
}

impl Key {
    /// `None` for a command without an id (0): carried out every time.
    fn of(c: &CommandV1) -> Option<Self> {
        (c.id != 0).then_some(Self {
            id: c.id,
            kind: c.kind,
            uid: c.uid,
            pid: c.pid,
        })
    }
}

/// The last [`REMEMBERED`] answered commands with their first answers, the oldest overwritten
/// first; allocated once.
struct Answered {
    slots: Vec<(Key, CommandReplyV1)>,
    next: usize,
}

impl Answered {
    fn new() -> Self {
        Self {
            slots: Vec::with_capacity(REMEMBERED),
            next: 0,
        }
    }

    fn find(&self, key: Key) -> Option<CommandReplyV1> {
        self.slots.iter().find(|(k, _)| *k == key).map(|(_, r)| *r)
    }

    fn insert(&mut self, key: Key, reply: CommandReplyV1) {
        if self.slots.len() < REMEMBERED {
            self.slots.push((key, reply));
        } else {
            self.slots[self.next] = (key, reply);
            self.next = (self.next + 1) % REMEMBERED;
        }
    }
}

/// The supervisor's end: waiting commands, answered one by one.
pub struct CommandServer {
    _node: Node<ipc::Service>,
    server: Srv,
    audit: std::fs::File,
    answered: Answered,
    /// Commands received and not answered yet: a repeat of one is not carried out either.
    in_progress: Vec<Key>,
    /// [`TEST_DELAY_ENV`]; `None` in production.
    test_delay: Option<Duration>,
}

impl std::fmt::Debug for CommandServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CommandServer").finish_non_exhaustive()
    }
}

/// One command received, to be answered with [`CommandServer::answer`] (until then, its repeats
/// are not carried out, nor answered).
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

/// The words of `c`'s command in the audit log.
fn what(c: &CommandV1) -> String {
    CommandKind::from_code(c.kind).map_or_else(
        || format!("unknown command {}", c.kind),
        |k| k.word().into(),
    )
}

/// The start of `c`'s audit line: when, uid, pid, id, who, the command.
fn audit_head(c: &CommandV1) -> String {
    let when = humantime::format_rfc3339_millis(std::time::SystemTime::now());
    format!(
        "{when} uid={} pid={} id={} who={:?} command={}",
        c.uid,
        c.pid,
        c.id,
        c.who.as_str(),
        what(c)
    )
}

fn accepted_word(r: &CommandReplyV1) -> &'static str {
    if r.accepted != 0 {
        "accepted"
    } else {
        "refused"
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
        let test_delay = std::env::var(TEST_DELAY_ENV)
            .ok()
            .and_then(|v| v.trim().parse::<u64>().ok())
            .filter(|ms| *ms > 0)
            .map(Duration::from_millis);
        if let Some(d) = test_delay {
            eprintln!(
                "servo: {TEST_DELAY_ENV} is set: answering each command but status {} ms late (a test setting)",
                d.as_millis()
            );
        }
        Ok(Self {
            _node: node,
            server,
            audit,
            answered: Answered::new(),
            in_progress: Vec::with_capacity(16),
            test_delay,
        })
    }

    /// The next waiting command to carry out, if any (never blocks). Repeats of a command
    /// already answered are answered here with its first answer, and written to the audit log
    /// as repeats; they are never returned.
    pub fn receive(&mut self) -> anyhow::Result<Option<Incoming>> {
        loop {
            let Some(req) = self
                .server
                .receive()
                .map_err(|e| anyhow::anyhow!("command channel: {e:?}"))?
            else {
                return Ok(None);
            };
            let command = *req.payload();
            if let Some(key) = Key::of(&command) {
                if let Some(reply) = self.answered.find(key) {
                    writeln!(
                        self.audit,
                        "{} repeat answer={} {:?} (repeat of command id {}, not executed again)",
                        audit_head(&command),
                        accepted_word(&reply),
                        reply.message.as_str(),
                        command.id
                    )
                    .context("writing the audit log")?;
                    // A client that timed out is gone: its answer has nowhere to go.
                    let _ = req.send_copy(reply);
                    continue;
                }
                if self.in_progress.contains(&key) {
                    // Dropped unanswered: the client sends it again, and that one finds the
                    // first answer.
                    writeln!(
                        self.audit,
                        "{} repeat (repeat of command id {} while it is carried out, not executed again)",
                        audit_head(&command),
                        command.id
                    )
                    .context("writing the audit log")?;
                    continue;
                }
                self.in_progress.push(key);
            }
            return Ok(Some(Incoming {
                kind: CommandKind::from_code(command.kind),
                command,
                req,
            }));
        }
    }

    /// Answers `incoming`, remembers the answer for its repeats and writes its audit line. A
    /// client that gave up waiting loses the answer; the line is written all the same.
    pub fn answer(
        &mut self,
        incoming: Incoming,
        accepted: bool,
        message: &str,
        status: StatusV1,
    ) -> anyhow::Result<()> {
        if let Some(d) = self.test_delay
            && incoming.kind != Some(CommandKind::Status)
        {
            std::thread::sleep(d);
        }
        let c = &incoming.command;
        let reply = CommandReplyV1 {
            accepted: u32::from(accepted),
            message: TextV1::new(message),
            status,
        };
        if let Some(key) = Key::of(c) {
            self.in_progress.retain(|k| *k != key);
            self.answered.insert(key, reply);
        }
        writeln!(
            self.audit,
            "{} answer={} {:?}",
            audit_head(c),
            accepted_word(&reply),
            message
        )
        .context("writing the audit log")?;
        // A client that timed out is gone: its answer has nowhere to go.
        let _ = incoming.req.send_copy(reply);
        Ok(())
    }
}

/// A new command id: unique to this invocation of a command (the process, the time, a count),
/// never 0.
pub fn new_command_id() -> u64 {
    static COUNT: AtomicU64 = AtomicU64::new(0);
    let n = COUNT.fetch_add(1, Ordering::Relaxed);
    let seed = (u64::from(std::process::id()) << 32)
        ^ servo_rt::monotonic_ns()
        ^ n.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    // splitmix64's finaliser: nearby seeds give unrelated ids.
    let mut z = seed.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    z.max(1)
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
    // One id for this command and all its resends.
    let command = CommandV1 {
        id: new_command_id(),
        kind: kind as u32,
        uid,
        pid: std::process::id(),
        who: TextV1::new(who),
    };
    let start = Instant::now();
    let until = start + timeout;
    let mut server_seen = false;
    // The server may not be connected yet: a request sent before it is seen is lost, so send
    // again until one is answered. With no server at all for a second, nothing is running. A
    // resend carries the same id: a server that was only slow answers it with its first answer
    // and does not carry the command out again.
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

#[cfg(test)]
mod tests {
    //! Server and clients in one process over iceoryx2, each test on a prefix of its own.

    use super::*;

    const LONG: Duration = Duration::from_secs(30);

    fn unique_prefix(tag: &str) -> String {
        format!("servo-test-commands-{tag}-{}", std::process::id())
    }

    /// Polls `f` until it gives a value; fails the test after `LONG`.
    fn wait_for<T>(what: &str, mut f: impl FnMut() -> Option<T>) -> T {
        let until = Instant::now() + LONG;
        loop {
            if let Some(v) = f() {
                return v;
            }
            assert!(Instant::now() < until, "waited {LONG:?} for {what}");
            std::thread::park_timeout(Duration::from_millis(2));
        }
    }

    /// A client thread sending `kinds` one after the other, each waiting for its answer.
    fn client(
        prefix: &str,
        kinds: Vec<CommandKind>,
    ) -> std::thread::JoinHandle<Vec<CommandReplyV1>> {
        let prefix = prefix.to_string();
        std::thread::spawn(move || {
            kinds
                .into_iter()
                .map(|k| send(&prefix, k, "test client", LONG).expect("an answer"))
                .collect()
        })
    }

    /// Serves until `client` has its answers, answering each command carried out with
    /// `vision restarted (N)`, N counting from 1; the number carried out and the answers.
    fn serve(
        server: &mut CommandServer,
        client: std::thread::JoinHandle<Vec<CommandReplyV1>>,
        mut carried_out: u32,
    ) -> (u32, Vec<CommandReplyV1>) {
        wait_for("the client's answers", || {
            while let Some(c) = server.receive().unwrap() {
                carried_out += 1;
                let message = format!("vision restarted ({carried_out})");
                server
                    .answer(c, true, &message, StatusV1::default())
                    .unwrap();
            }
            client.is_finished().then_some(())
        });
        (carried_out, client.join().unwrap())
    }

    fn audit_lines(path: &Path) -> Vec<String> {
        std::fs::read_to_string(path)
            .unwrap_or_default()
            .lines()
            .map(str::to_string)
            .collect()
    }

    /// The `id=` of an audit line.
    fn id_of(line: &str) -> &str {
        line.split_whitespace()
            .find_map(|w| w.strip_prefix("id="))
            .expect("an id= in the audit line")
    }

    #[test]
    fn a_command_resent_to_a_slow_server_is_carried_out_once() {
        let prefix = unique_prefix("slow");
        let dir = tempfile::tempdir().unwrap();
        let audit = dir.path().join("audit.log");
        let mut server = CommandServer::open(&prefix, &audit).unwrap();
        let c = client(&prefix, vec![CommandKind::RestartVision]);

        let first = wait_for("the command", || server.receive().unwrap());
        assert_ne!(first.command.id, 0, "a client's command has an id");
        // A slow supervisor: it has carried the command out but answers only once the client,
        // with no answer after 500 ms, has sent it again.
        wait_for("the client's resend", || {
            server.server.has_requests().unwrap().then_some(())
        });
        server
            .answer(first, true, "vision restarted (1)", StatusV1::default())
            .unwrap();
        let (carried_out, replies) = serve(&mut server, c, 1);

        assert_eq!(carried_out, 1, "the resend was carried out again");
        assert_eq!(replies[0].accepted, 1);
        assert_eq!(
            replies[0].message.as_str(),
            "vision restarted (1)",
            "the repeat gets the first answer"
        );
        let lines = audit_lines(&audit);
        let done: Vec<_> = lines
            .iter()
            .filter(|l| l.contains("command=restart-vision answer=accepted"))
            .collect();
        assert_eq!(done.len(), 1, "one audit line for the restart:\n{lines:#?}");
        let repeats: Vec<_> = lines
            .iter()
            .filter(|l| l.contains("not executed again"))
            .collect();
        assert!(
            !repeats.is_empty(),
            "no repeat in the audit log:\n{lines:#?}"
        );
        for r in &repeats {
            assert_eq!(id_of(r), id_of(done[0]), "{lines:#?}");
            assert!(
                r.contains(&format!("repeat of command id {}", id_of(r))),
                "{r}"
            );
            assert!(
                r.contains(
                    "command=restart-vision repeat answer=accepted \"vision restarted (1)\""
                ),
                "{r}"
            );
        }
        assert_eq!(lines.len(), 1 + repeats.len(), "{lines:#?}");
    }

    #[test]
    fn a_repeat_while_the_command_is_carried_out_is_not_carried_out() {
        let prefix = unique_prefix("busy");
        let dir = tempfile::tempdir().unwrap();
        let audit = dir.path().join("audit.log");
        let mut server = CommandServer::open(&prefix, &audit).unwrap();
        let c = client(&prefix, vec![CommandKind::Arm]);

        // Held unanswered while the client resends: the resend is not returned.
        let first = wait_for("the command", || server.receive().unwrap());
        wait_for("the resend, seen as a repeat", || {
            assert!(server.receive().unwrap().is_none(), "a repeat was returned");
            audit_lines(&audit)
                .iter()
                .any(|l| l.contains("while it is carried out, not executed again"))
                .then_some(())
        });
        server
            .answer(first, true, "armed (1)", StatusV1::default())
            .unwrap();
        let (carried_out, replies) = serve(&mut server, c, 1);

        assert_eq!(carried_out, 1);
        assert_eq!(replies[0].message.as_str(), "armed (1)");
        let lines = audit_lines(&audit);
        assert_eq!(
            lines
                .iter()
                .filter(|l| l.contains("command=arm answer=accepted"))
                .count(),
            1,
            "{lines:#?}"
        );
    }

    #[test]
    fn each_invocation_of_a_command_is_carried_out() {
        let prefix = unique_prefix("twice");
        let dir = tempfile::tempdir().unwrap();
        let audit = dir.path().join("audit.log");
        let mut server = CommandServer::open(&prefix, &audit).unwrap();
        let c = client(
            &prefix,
            vec![CommandKind::RestartVision, CommandKind::RestartVision],
        );
        let (carried_out, replies) = serve(&mut server, c, 0);

        assert_eq!(carried_out, 2, "two `servo restart vision` restart twice");
        assert_eq!(replies[0].message.as_str(), "vision restarted (1)");
        assert_eq!(replies[1].message.as_str(), "vision restarted (2)");
        let lines = audit_lines(&audit);
        assert_eq!(lines.len(), 2, "{lines:#?}");
        assert_ne!(id_of(&lines[0]), id_of(&lines[1]), "{lines:#?}");
        assert!(lines.iter().all(|l| !l.contains("repeat")), "{lines:#?}");
    }

    #[test]
    fn the_last_commands_are_remembered_and_ids_are_new() {
        let key = |id| Key {
            id,
            kind: CommandKind::Arm as u32,
            uid: 1,
            pid: 2,
        };
        let mut answered = Answered::new();
        for id in 1..=REMEMBERED as u64 + 1 {
            answered.insert(
                key(id),
                CommandReplyV1 {
                    accepted: 1,
                    message: TextV1::new(&id.to_string()),
                    ..CommandReplyV1::default()
                },
            );
        }
        assert_eq!(answered.slots.len(), REMEMBERED, "a fixed ring");
        assert!(answered.find(key(1)).is_none(), "the oldest is forgotten");
        let last = REMEMBERED as u64 + 1;
        assert_eq!(
            answered.find(key(last)).unwrap().message.as_str(),
            last.to_string()
        );
        assert_eq!(answered.find(key(2)).unwrap().message.as_str(), "2");
        // The same id from another process, or for another command, is not a repeat.
        assert!(answered.find(Key { pid: 3, ..key(2) }).is_none());
        assert!(
            answered
                .find(Key {
                    kind: CommandKind::Disarm as u32,
                    ..key(2)
                })
                .is_none()
        );
        // A command without an id is never a repeat.
        assert!(Key::of(&CommandV1::default()).is_none());

        let ids: std::collections::HashSet<u64> = (0..10_000).map(|_| new_command_id()).collect();
        assert_eq!(ids.len(), 10_000, "ids repeat");
        assert!(!ids.contains(&0));
    }
}
