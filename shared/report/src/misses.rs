//! Every missed reply attributed to one cause, from the simulator's per-tick record
//! ([`SimTick`]) and the host's telemetry ([`TelemetryRow`]).
//!
//! A reply to tick k has a budget: from the moment the request's last byte is due off the wire
//! to the deadline, less the reply's own wire time. Four parties spend it:
//! - the simulator, writing the request to the port late (its loop woke late);
//! - the transport, the pseudo-terminal and the kernel workers behind it, carrying the request
//!   to the host and the reply back (the reply leg also holds the simulator's own wake-up on
//!   the reply's bytes: without kernel timestamps the two cannot be told apart);
//! - the host, from the request received to the reply written.
//!
//! A miss is a link error when the simulator injected a fault, or saw a link event (a CRC
//! error, a NAK, a retransmission), in the tick or the two before it: a retransmission occupies
//! the line for the ticks after the fault. A request the link held back (its window full of
//! messages the host had not yet acknowledged) takes the cause of the misses just before it. Otherwise it goes to whichever party took the most of
//! the budget; when the parts add up to less than the budget, the records do not explain it.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use crate::sim_ticks::{Outcome, SimTick};
use crate::telemetry::TelemetryRow;

/// Ticks before a miss in which a fault or link event explains it.
pub const FAULT_WINDOW_TICKS: usize = 2;

/// DDCMP's window: a request held back because it is full follows the misses of at most this
/// many ticks before it.
const WINDOW_TICKS: u32 = 8;

/// Why a reply missed its deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MissCause {
    /// The host took the most of the budget between receiving the request and writing the
    /// reply.
    HostLate,
    /// The request or the reply sat in the pseudo-terminal and kernel workers.
    TransportLate,
    /// The simulator's own loop woke late and wrote the request late.
    SimulatorLate,
    /// A fault injected (or a link error seen) in the tick or just before it.
    LinkError,
    /// The records do not explain it.
    Unexplained,
}

/// One missed reply and what the records say of it. Times in nanoseconds; `None` where a
/// record is missing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Attribution {
    /// The simulator's ALTER tick index.
    pub index: u32,
    /// The host's (unwrapped) tick of the request.
    pub tick: Option<u64>,
    pub cause: MissCause,
    pub simulator_ns: Option<u64>,
    pub transport_ns: Option<u64>,
    pub host_ns: Option<u64>,
    /// The budget the three shared.
    pub budget_ns: u64,
}

/// Missed replies by cause.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MissCounts {
    pub host_late: u64,
    pub transport_late: u64,
    pub simulator_late: u64,
    pub link_error: u64,
    pub unexplained: u64,
}

impl MissCounts {
    pub fn of(a: &[Attribution]) -> Self {
        let mut c = Self::default();
        for m in a {
            *match m.cause {
                MissCause::HostLate => &mut c.host_late,
                MissCause::TransportLate => &mut c.transport_late,
                MissCause::SimulatorLate => &mut c.simulator_late,
                MissCause::LinkError => &mut c.link_error,
                MissCause::Unexplained => &mut c.unexplained,
            } += 1;
        }
        c
    }
    pub fn total(&self) -> u64 {
        self.host_late
            + self.transport_late
            + self.simulator_late
            + self.link_error
            + self.unexplained
    }
}

/// The simulator's wire ticks unwrapped as the host unwraps them (the first as it is, then by
/// 16-bit differences), so they join the telemetry's `tick`.
fn unwrapped(ticks: &[SimTick]) -> Vec<Option<u64>> {
    let mut prev: Option<(u16, u64)> = None;
    ticks
        .iter()
        .map(|t| {
            let w = t.wire_tick?;
            let n = match prev {
                Some((p, n)) => n + w.wrapping_sub(p) as u64,
                None => w as u64,
            };
            prev = Some((w, n));
            Some(n)
        })
        .collect()
}

/// Attributes every tick the simulator recorded as [`Outcome::Missed`]. `reply_wire_ns` is the
/// time the reply's frame takes on the wire (`servo_link::wire`), part of nobody's budget.
pub fn attribute(sim: &[SimTick], host: &[TelemetryRow], reply_wire_ns: u64) -> Vec<Attribution> {
    let by_tick: HashMap<u64, &TelemetryRow> = host.iter().map(|r| (r.tick, r)).collect();
    let ticks = unwrapped(sim);
    let mut out = Vec::new();
    for (i, t) in sim.iter().enumerate() {
        if t.outcome != Outcome::Missed {
            continue;
        }
        let due = t.request_due_ns.unwrap_or(t.scheduled_ns);
        let budget = t
            .deadline_ns
            .saturating_sub(reply_wire_ns)
            .saturating_sub(due);
        let tick = ticks[i];
        let h = tick.and_then(|k| by_tick.get(&k)).copied();
        // A request never seen leaving by its judgement left after it: the simulator held it
        // past the whole tick (its loop did not run), so its part is at least that long.
        let left = t.request_left_ns.or(h.and(t.judged_ns));
        let simulator = left.map(|l| l.saturating_sub(due));
        let transport = match (left, h) {
            (Some(left), Some(h)) => {
                // The reply leg: until its last byte arrived less its own wire time (bytes
                // still on the line ahead of it count: the line was busy), or, when it never
                // arrived, at least until it was read or the miss was judged.
                let back = match t.reply_arrival_ns {
                    Some(a) => a.saturating_sub(reply_wire_ns),
                    None => t.reply_read_ns.or(t.judged_ns).unwrap_or(t.deadline_ns),
                };
                Some(h.request_ns.saturating_sub(left) + back.saturating_sub(h.reply_ns))
            }
            _ => None,
        };
        let host_ns = h.map(|h| h.reply_ns.saturating_sub(h.request_ns));
        let window = &sim[i.saturating_sub(FAULT_WINDOW_TICKS)..=i];
        let cause = if window.iter().any(|w| w.faults > 0 || w.link_events > 0) {
            MissCause::LinkError
        } else if t.request_due_ns.is_none() {
            // The link held the request back: its window was full because the host's
            // acknowledgements (carried by its replies) were late. The same cause as the misses
            // just before it, the transport's when there is none.
            out.iter()
                .rev()
                .take_while(|m: &&Attribution| m.index + WINDOW_TICKS >= t.index)
                .map(|m| m.cause)
                .find(|c| *c != MissCause::Unexplained)
                .unwrap_or(MissCause::TransportLate)
        } else {
            match (simulator, transport, host_ns) {
                (Some(s), Some(tr), Some(hn)) if s + tr + hn > budget => {
                    if hn >= s && hn >= tr {
                        MissCause::HostLate
                    } else if s >= tr {
                        MissCause::SimulatorLate
                    } else {
                        MissCause::TransportLate
                    }
                }
                // The request never left, and the loop woke later than the budget.
                (None, _, _) if t.woke_late_ns > budget => MissCause::SimulatorLate,
                _ => MissCause::Unexplained,
            }
        };
        out.push(Attribution {
            index: t.index,
            tick,
            cause,
            simulator_ns: simulator,
            transport_ns: transport,
            host_ns,
            budget_ns: budget,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    /// Tick `i` at 28 ms, request due 9 ms in, deadline 26 ms in; `left`, `host`, `back` the
    /// delays of each party in ms.
    fn tick(i: u32, outcome: Outcome, left: u64) -> SimTick {
        let s = 1_000 * MS + i as u64 * 28 * MS;
        SimTick {
            index: i,
            wire_tick: Some(65_530u16.wrapping_add(i as u16)),
            scheduled_ns: s,
            woke_late_ns: 0,
            request_due_ns: Some(s + 9 * MS),
            request_left_ns: Some(s + 9 * MS + left * MS),
            reply_read_ns: None,
            reply_arrival_ns: None,
            deadline_ns: s + 26 * MS,
            judged_ns: Some(s + 28 * MS),
            outcome,
            faults: 0,
            link_events: 0,
        }
    }

    fn host(t: &SimTick, tick: u64, transport: u64, took: u64) -> TelemetryRow {
        let request_ns = t.request_left_ns.unwrap() + transport * MS;
        (&servo_messages::ControlTelemetryV1 {
            tick,
            request_ns,
            reply_ns: request_ns + took * MS,
            pose_capture_ns: 0,
            error: [0.0; 6],
            correction: [0.0; 6],
            w_h_g: servo_messages::PoseV1 {
                translation: [0.0; 3],
                rotation: [0.0; 3],
            },
            flags: 0,
            poses_used: 0,
            arm_drift: [0.0; 2],
        })
            .into()
    }

    #[test]
    fn each_miss_goes_to_the_party_that_took_the_budget_and_wraps_join() {
        // Budget: 26 - 9 - 12 (reply wire) = 5 ms.
        let mut sim: Vec<SimTick> = (0..8).map(|i| tick(i, Outcome::Applied, 0)).collect();
        sim[2] = tick(2, Outcome::Missed, 0); // host 7 ms
        sim[4] = tick(4, Outcome::Missed, 6); // simulator 6 ms
        sim[6] = tick(6, Outcome::Missed, 0); // transport 8 ms
        sim[7] = tick(7, Outcome::Missed, 0); // 1 ms in all: unexplained
        let reply_read = |t: &mut SimTick, after_request_left: u64| {
            t.reply_read_ns = Some(t.request_left_ns.unwrap() + after_request_left * MS)
        };
        for t in sim.iter_mut() {
            reply_read(t, 1);
        }
        reply_read(&mut sim[2], 8);
        reply_read(&mut sim[6], 9);
        let host_rows: Vec<TelemetryRow> = sim
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let took = if i == 2 { 7 } else { 0 };
                let tr = if i == 6 { 8 } else { 0 };
                // The wire tick wrapped past 65535 after index 5: the host unwrapped it.
                host(t, 65_530 + i as u64, tr, took)
            })
            .collect();
        let a = attribute(&sim, &host_rows, 12 * MS);
        let causes: Vec<_> = a.iter().map(|m| (m.index, m.cause)).collect();
        assert_eq!(
            causes,
            vec![
                (2, MissCause::HostLate),
                (4, MissCause::SimulatorLate),
                (6, MissCause::TransportLate),
                (7, MissCause::Unexplained),
            ]
        );
        assert_eq!(a[2].tick, Some(65_536));
        assert_eq!(a[0].budget_ns, 5 * MS);
        let c = MissCounts::of(&a);
        assert_eq!((c.host_late, c.unexplained, c.total()), (1, 1, 4));
    }

    #[test]
    fn a_fault_in_the_tick_or_the_two_before_it_makes_a_link_error() {
        let mut sim: Vec<SimTick> = (0..6).map(|i| tick(i, Outcome::Applied, 0)).collect();
        sim[1].faults = 1;
        sim[3] = tick(3, Outcome::Missed, 0);
        sim[5] = tick(5, Outcome::Missed, 0);
        sim[5].link_events = 2;
        let a = attribute(&sim, &[], 12 * MS);
        assert_eq!(a[0].cause, MissCause::LinkError);
        assert_eq!(a[1].cause, MissCause::LinkError);
        // A request the simulator had not written by its judgement, which the host still got:
        // the simulator held it for the whole tick.
        let mut held = sim.clone();
        held[1].faults = 0;
        held[5].link_events = 0;
        held[3].request_left_ns = None;
        let rows: Vec<TelemetryRow> = held
            .iter()
            .map(|t| {
                let mut t = *t;
                t.request_left_ns = Some(t.judged_ns.unwrap() + MS);
                host(&t, 65_530 + t.index as u64, 0, 0)
            })
            .collect();
        let a = attribute(&held, &rows, 12 * MS);
        assert_eq!(a[0].cause, MissCause::SimulatorLate, "{a:?}");
        // Without the fault, and with no host record, nothing explains tick 3.
        sim[1].faults = 0;
        assert_eq!(
            attribute(&sim, &[], 12 * MS)[0].cause,
            MissCause::Unexplained
        );
    }
}
