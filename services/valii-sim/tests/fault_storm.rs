//! 10,000 injected link faults, one after the other, between the host's protocol logic
//! ([`servo_link::HostLink`]) and the simulated VAL II ([`valii_sim::Valii`]), in memory on a
//! simulated clock (no real time, no pty: seconds of CPU for hours of link time).
//!
//! A fault injector sits on the line in both directions. Each fault is one of: a flipped bit,
//! a dropped byte, a run of garbage inserted, a message cut short, a message duplicated, two
//! data messages swapped, the line dead in both directions for 30 to 200 ms, a STRT from the
//! controller in the middle of ALTER, a NAK from the controller (the host's next message
//! damaged on arrival, see `simulator.faults.nak_at_ticks`). After each fault the run waits
//! until ALTER is back to steady servoing (five corrections applied in a row) before the next.
//!
//! The host behaves as the control process does, plus what an operator would do: it answers
//! every request 1 ms after it arrives, and when ALTER ends by an error (ALT_ERR) and no request
//! follows within 100 ms it restarts the link, which starts ALTER again (`start = "link-up"`).
//!
//! Pass rule: no panic; after every fault the link and ALTER are steady again within 30 s of
//! link time (no hang); every fault is counted by the side that received it (decoder errors for
//! damage, `duplicates`, `out_of_sequence`, the controller's missed ticks for a dead line, the
//! host's `link_restarts`, NAKs received), checked fault by fault; each kind is injected at
//! least 500 times.
//!
//! The profile is the reconstructed one (19200 baud; and again at the simulated installation's
//! 38400) with the REP timer at 100 ms (3 s in the profile): a lost in-sequence message is only
//! recovered by REP, and the storm is about the code paths, not about waiting.

use servo_config::link::AlterProfile;
use servo_config::simulator::SimulatorSection;
use servo_link::frame::{DATA_OVERHEAD, ENQ, HEADER_LEN, SOH};
use servo_link::{AlterState, Correction, Event, HostLink, LinkState};
use valii_sim::wire::Rng;
use valii_sim::{AlterPhase, SimSettings, Valii};

const MS: u64 = 1_000_000;
const S: u64 = 1_000 * MS;
const FAULTS: usize = 10_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    BitFlip,
    DropByte,
    Garbage,
    Truncate,
    Duplicate,
    Reorder,
    Silence,
    Restart,
    Nak,
}

const KINDS: [Kind; 9] = [
    Kind::BitFlip,
    Kind::DropByte,
    Kind::Garbage,
    Kind::Truncate,
    Kind::Duplicate,
    Kind::Reorder,
    Kind::Silence,
    Kind::Restart,
    Kind::Nak,
];

/// Length of the first message of `chunk`, when it starts with one.
fn first_message_len(chunk: &[u8]) -> Option<usize> {
    match *chunk.first()? {
        ENQ => Some(HEADER_LEN),
        SOH if chunk.len() >= 3 => {
            Some(DATA_OVERHEAD + (chunk[1] as usize | ((chunk[2] as usize & 0x3F) << 8)))
        }
        _ => None,
    }
    .filter(|&n| n <= chunk.len())
}

/// One direction of the line, with the fault armed for it.
#[derive(Default)]
struct Line {
    armed: Option<Kind>,
    /// A data chunk held back, to be delivered after the next data chunk.
    held: Option<Vec<u8>>,
    /// The fault has been applied to a chunk.
    done: bool,
    dead_until: u64,
}

impl Line {
    /// Passes one chunk (bytes written to or read from the port at once) through the fault.
    fn pass(&mut self, t: u64, chunk: Vec<u8>, rng: &mut Rng) -> Vec<Vec<u8>> {
        if t < self.dead_until {
            if chunk.first() == Some(&SOH) {
                self.done = true;
            }
            return vec![];
        }
        let Some(kind) = self.armed else {
            return vec![chunk];
        };
        let Some(len) = first_message_len(&chunk) else {
            return vec![chunk];
        };
        let mut c = chunk;
        let pick = |rng: &mut Rng, n: usize| (rng.next_u64() % n as u64) as usize;
        let out = match kind {
            Kind::BitFlip => {
                let i = pick(rng, len);
                c[i] ^= 1 << pick(rng, 8);
                vec![c]
            }
            Kind::DropByte => {
                c.remove(pick(rng, len));
                vec![c]
            }
            Kind::Garbage => {
                let n = 1 + pick(rng, 20);
                let at = if rng.unit() < 0.5 { 0 } else { len };
                let g: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
                c.splice(at..at, g);
                vec![c]
            }
            Kind::Truncate => {
                let cut = 1 + pick(rng, len - 1);
                c.drain(len - cut..len);
                vec![c]
            }
            Kind::Duplicate if c[0] == SOH => vec![c[..len].to_vec(), c],
            Kind::Reorder if c[0] == SOH => match self.held.take() {
                None => {
                    self.held = Some(c);
                    return vec![];
                }
                Some(h) => vec![c, h],
            },
            _ => return vec![c],
        };
        self.armed = None;
        self.done = true;
        out
    }
}

struct Storm {
    sim: Valii,
    host: HostLink,
    t: u64,
    next_tick: u64,
    tick_ns: u64,
    due: Vec<(u64, u16)>,
    restart_at: Option<u64>,
    to_host: Line,
    to_sim: Line,
    rng: Rng,
    buf: Vec<u8>,
    link_restarted_events: u64,
}

impl Storm {
    fn new(baud: u32) -> Self {
        let profile = AlterProfile {
            rep_timeout_s: 0.1,
            baud,
            ..AlterProfile::default()
        };
        let s = SimSettings {
            profile: profile.clone(),
            sim: SimulatorSection::default(),
            watched: Default::default(),
            seed: 7,
        };
        let mut v = Valii::new(&s).expect("simulator");
        let mut host = HostLink::new(&profile);
        let t = S;
        v.start(t);
        host.start(t).expect("STRT");
        Self {
            sim: v,
            host,
            t,
            next_tick: t,
            tick_ns: (profile.tick_ms * 1e6) as u64,
            due: Vec::new(),
            restart_at: None,
            to_host: Line::default(),
            to_sim: Line::default(),
            rng: Rng::new(12345),
            buf: vec![0; 16 * 1024],
            link_restarted_events: 0,
        }
    }

    /// One step of simulated time: to the next thing due (ticks, wire deliveries, timers,
    /// replies), at most 1 ms.
    fn step(&mut self) {
        let mut next = self.next_tick.min(self.sim.next_wakeup());
        next = next.min(self.host.next_timer());
        if let Some(d) = self.due.iter().map(|d| d.0).min() {
            next = next.min(d);
        }
        if let Some(r) = self.restart_at {
            next = next.min(r);
        }
        self.t = next.clamp(self.t + 10_000, self.t + MS);
        let t = self.t;
        while self.next_tick <= t {
            self.sim.tick(self.next_tick);
            self.next_tick += self.tick_ns;
        }
        self.sim.service(t);
        let n = self.sim.take_output(t, &mut self.buf);
        if n > 0 {
            let chunk = self.buf[..n].to_vec();
            for c in self.to_host.pass(t, chunk, &mut self.rng) {
                self.host.on_bytes(t, &c).expect("host on_bytes");
            }
        }
        self.host.poll_timers(t).expect("host timers");
        while let Some(e) = self.host.poll_event() {
            match e {
                Event::Request { tick, .. } => {
                    // ALTER is on again: no restart needed.
                    self.restart_at = None;
                    self.due.push((t + MS, tick));
                }
                // ALTER ended by an error: restart the link unless ALTER comes back by itself
                // (after a link restart the controller reports ALT_ERR 4, then starts again).
                Event::AlterEnded { code } if code != 0 => self.restart_at = Some(t + 100 * MS),
                Event::LinkRestarted => self.link_restarted_events += 1,
                _ => {}
            }
        }
        if self.restart_at.is_some_and(|r| r <= t) {
            self.restart_at = None;
            self.due.clear();
            self.host.start(t).expect("host STRT");
        }
        let mut i = 0;
        while i < self.due.len() {
            if self.due[i].0 <= t {
                let (_, tick) = self.due.swap_remove(i);
                // The link may be restarting: a reply that cannot be sent is simply not sent.
                let _ = self.host.reply(t, tick, &Correction::ZERO);
            } else {
                i += 1;
            }
        }
        let out = self.host.tx_pending().to_vec();
        if !out.is_empty() {
            self.host.consume_tx(out.len());
            for c in self.to_sim.pass(t, out, &mut self.rng) {
                self.sim.on_bytes(t, &c);
            }
        }
    }

    fn steady(&self, applied_since: u64) -> bool {
        self.sim.phase() == AlterPhase::On
            && self.sim.link_state() == LinkState::Running
            && self.host.state().link == LinkState::Running
            && self.host.state().alter == AlterState::On
            && self.sim.consecutive_misses() == 0
            && self.sim.counters().applied >= applied_since + 5
            && self.to_host.held.is_none()
            && self.to_sim.held.is_none()
            && self.restart_at.is_none()
    }

    /// Runs until steady (five more corrections applied, nothing pending), up to `limit` of
    /// simulated time; false on a hang.
    fn settle(&mut self, limit: u64) -> bool {
        let from = self.sim.counters().applied;
        let until = self.t + limit;
        while self.t < until {
            self.step();
            if self.steady(from) {
                return true;
            }
        }
        false
    }
}

/// What the receiving side counted so far, for one fault's check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Seen {
    sim_damage: u64,
    host_damage: u64,
    sim_dup: u64,
    host_dup: u64,
    sim_ooo: u64,
    host_ooo: u64,
    sim_missed: u64,
    host_restarts: u64,
    host_naks_received: u64,
    sim_naks_forced: u64,
}

fn damage(d: &servo_link::decoder::DecoderCounters) -> u64 {
    d.header_crc_errors + d.data_crc_errors + d.too_long + d.header_format + d.resyncs
}

fn seen(s: &Storm) -> Seen {
    let sl = s.sim.link_counters();
    let hl = s.host.counters().link;
    Seen {
        sim_damage: damage(&sl.decoder),
        host_damage: damage(&hl.decoder),
        sim_dup: sl.duplicates,
        host_dup: hl.duplicates,
        sim_ooo: sl.out_of_sequence,
        host_ooo: hl.out_of_sequence,
        sim_missed: s.sim.counters().missed,
        host_restarts: hl.link_restarts,
        host_naks_received: hl.naks_received,
        sim_naks_forced: s.sim.fault_counters().naks_forced,
    }
}

#[test]
fn ten_thousand_link_faults_are_all_counted_and_survived() {
    storm(AlterProfile::default().baud);
}

/// The same at the simulated installation's 38400 baud, where a retransmission fits in a tick.
#[test]
fn ten_thousand_link_faults_at_38400_baud() {
    storm(38400);
}

fn storm(baud: u32) {
    let mut s = Storm::new(baud);
    assert!(s.settle(10 * S), "ALTER never started");
    let mut injected = [0usize; KINDS.len()];
    // Per kind: faults that ended ALTER (the controller's ALT_ERR), and the longest time from
    // the fault to steady servoing again.
    let mut ended = [0u64; KINDS.len()];
    let mut worst_ns = [0u64; KINDS.len()];
    let started = std::time::Instant::now();
    let link_t0 = s.t;
    for i in 0..FAULTS {
        let k = (s.rng.next_u64() % KINDS.len() as u64) as usize;
        let kind = KINDS[k];
        let to_host = s.rng.unit() < 0.5;
        let before = seen(&s);
        let (t_fault, errs_before) = (s.t, s.sim.counters().alt_err_sent);
        match kind {
            Kind::Restart => s.sim.restart_link(s.t),
            Kind::Nak => s.sim.force_nak(),
            Kind::Silence => {
                let d = 30 * MS + s.rng.next_u64() % (170 * MS);
                s.to_host.dead_until = s.t + d;
                s.to_sim.dead_until = s.t + d;
            }
            _ => {
                let line = if to_host {
                    &mut s.to_host
                } else {
                    &mut s.to_sim
                };
                line.armed = Some(kind);
                line.done = false;
            }
        }
        // Wait for the fault to happen (a chunk to apply it to), then for steady servoing.
        let applied = |s: &Storm| match kind {
            Kind::Restart => seen(s).host_restarts > before.host_restarts,
            Kind::Nak => seen(s).sim_naks_forced > before.sim_naks_forced,
            Kind::Silence => s.t >= s.to_host.dead_until,
            _ => {
                if to_host {
                    s.to_host.done
                } else {
                    s.to_sim.done
                }
            }
        };
        let until = s.t + 30 * S;
        while !applied(&s) && s.t < until {
            s.step();
        }
        assert!(
            applied(&s),
            "fault {i} ({kind:?}, to host {to_host}) was never applied"
        );
        assert!(
            s.settle(30 * S),
            "fault {i} ({kind:?}, to host {to_host}): no steady ALTER 30 s later: sim {:?} {:?}, host {:?} {:?}",
            s.sim.phase(),
            s.sim.counters(),
            s.host.state(),
            s.host.counters()
        );
        let after = seen(&s);
        let counted = match kind {
            Kind::BitFlip | Kind::DropByte | Kind::Garbage | Kind::Truncate => {
                if to_host {
                    after.host_damage > before.host_damage
                } else {
                    after.sim_damage > before.sim_damage
                }
            }
            Kind::Duplicate => {
                if to_host {
                    after.host_dup > before.host_dup
                } else {
                    after.sim_dup > before.sim_dup
                }
            }
            Kind::Reorder => {
                if to_host {
                    after.host_ooo > before.host_ooo
                } else {
                    after.sim_ooo > before.sim_ooo
                }
            }
            Kind::Silence => after.sim_missed > before.sim_missed,
            Kind::Restart => after.host_restarts > before.host_restarts,
            Kind::Nak => {
                after.sim_naks_forced == before.sim_naks_forced + 1
                    && after.host_naks_received > before.host_naks_received
            }
        };
        assert!(
            counted,
            "fault {i} ({kind:?}, to host {to_host}) was not counted: before {before:?}, after {after:?}"
        );
        injected[k] += 1;
        ended[k] += s.sim.counters().alt_err_sent - errs_before;
        worst_ns[k] = worst_ns[k].max(s.t - t_fault);
    }
    let link_s = (s.t - link_t0) as f64 / S as f64;
    eprintln!(
        "{baud} baud: {FAULTS} faults in {:.1} s of link time, {:.2} s of CPU: {:?}",
        link_s,
        started.elapsed().as_secs_f64(),
        KINDS.iter().zip(injected).collect::<Vec<_>>()
    );
    for k in 0..KINDS.len() {
        eprintln!(
            "{:?}: {} injected, {} ended ALTER, back to steady within {:.0} ms",
            KINDS[k],
            injected[k],
            ended[k],
            worst_ns[k] as f64 / MS as f64
        );
    }
    eprintln!(
        "controller {:?}\n{:?}\nhost {:?}",
        s.sim.counters(),
        s.sim.link_counters(),
        s.host.counters()
    );
    for (kind, n) in KINDS.iter().zip(injected) {
        assert!(n >= 500, "only {n} faults of kind {kind:?}");
    }
}
