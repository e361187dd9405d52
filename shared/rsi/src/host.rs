//! The host's side of RSI, sans I/O: take each datagram from the controller, tell a new
//! request from a repeated or old one, count the controller cycles never seen, read back the
//! controller's own late-reply counter, and write the reply that echoes the request's IPOC.
//!
//! Each request is answered at most once; a newer request replaces an unanswered one (which
//! is then counted as superseded: the controller will count it late). Real time: after
//! [`RsiHost::new`] nothing allocates, blocks or panics.

use servo_udp_host::{Exchange, ExchangeCounts};

use crate::error::{ConfigError, ParseError, ReplyError};
use crate::limits::RsiCycle;
use crate::rob::{RobMsg, parse_rob};
use crate::sen::{SenConfig, write_sen};

/// What the host must know about the controller's setup.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HostConfig {
    /// The reply's Type, correction element and precision (the ETHERNET object's file).
    pub sen: SenConfig,
    /// The interpolation cycle.
    pub cycle: RsiCycle,
    /// How much IPOC grows from one cycle to the next (the cycle in ms for a KUKA controller
    /// whose IPOC counts milliseconds; 1 for kuka_experimental's Python simulator).
    pub ipoc_step: u64,
}

impl HostConfig {
    /// Cartesian `RKorr` replies of Type `ImFree`, IPOC stepping by the cycle in ms.
    pub fn cartesian(cycle: RsiCycle) -> Self {
        Self {
            sen: SenConfig::imfree_cartesian(),
            cycle,
            ipoc_step: cycle.ipoc_step_ms(),
        }
    }

    /// Cartesian `RKorr` replies of Type `sen_type`, a `cycle_ms` cycle (4 or 12), IPOC growing
    /// by `ipoc_step` a cycle: what `[link.rsi]` configures.
    pub fn cartesian_of(
        sen_type: &str,
        cycle_ms: u32,
        ipoc_step: u64,
    ) -> Result<Self, ConfigError> {
        Ok(Self {
            sen: SenConfig::new(sen_type, crate::sen::KorrKind::Cartesian)?,
            cycle: RsiCycle::from_ms(cycle_ms)?,
            ipoc_step,
        })
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.ipoc_step == 0 {
            return Err(ConfigError::BadIpocStep);
        }
        Ok(())
    }
}

/// How a request's IPOC relates to the last one seen; a gap's `missed` is rounded down when
/// it is not a whole number of IPOC steps.
pub type Sequence = servo_udp_host::Sequence<u64>;

/// One message from the controller and how it fits the sequence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Request {
    pub rob: RobMsg,
    pub sequence: Sequence,
    /// When it was taken in (CLOCK_MONOTONIC ns, the caller's clock).
    pub received_ns: u64,
}

/// The host's counters, cumulative since start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct HostCounters {
    /// Datagrams, unreadable ones, fresh requests, IPOC gaps and the cycles they missed,
    /// repeated and old IPOCs, superseded requests, replies (servo-udp-host's bookkeeping).
    pub exchange: ExchangeCounts,
    /// Gaps that were not a whole number of IPOC steps.
    pub ipoc_irregular: u64,
    /// The controller's late-reply counter (`Delay D`) in the last request that had it.
    pub controller_delay: u64,
    /// Its value in the first request that had it (the counter starts with RSI_ON, not with us).
    pub controller_delay_first: u64,
}

impl HostCounters {
    /// Late replies the controller counted while this host ran.
    pub fn controller_late_since_start(&self) -> u64 {
        self.controller_delay
            .saturating_sub(self.controller_delay_first)
    }
}

/// The host's protocol state.
#[derive(Debug, Clone)]
pub struct RsiHost {
    config: HostConfig,
    last_ipoc: Option<u64>,
    /// The fresh request not yet answered (its IPOC) and the counts.
    exchange: Exchange<u64>,
    seen_delay: bool,
    counters: HostCounters,
}

impl RsiHost {
    pub fn new(config: HostConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(Self {
            config,
            last_ipoc: None,
            exchange: Exchange::new(),
            seen_delay: false,
            counters: HostCounters::default(),
        })
    }

    pub fn config(&self) -> &HostConfig {
        &self.config
    }

    pub fn counters(&self) -> HostCounters {
        HostCounters {
            exchange: self.exchange.counts(),
            ..self.counters
        }
    }

    /// The IPOC of the request waiting for its reply, if any.
    pub fn pending(&self) -> Option<u64> {
        self.exchange.pending()
    }

    /// Takes one datagram from the controller, received at `now_ns`.
    pub fn on_datagram(&mut self, now_ns: u64, datagram: &[u8]) -> Result<Request, ParseError> {
        let rob = self.exchange.datagram(parse_rob(datagram))?;
        let step = self.config.ipoc_step;
        let sequence = match self.last_ipoc {
            None => Sequence::First,
            Some(last) if rob.ipoc == last => Sequence::Repeated,
            Some(last) if rob.ipoc < last => Sequence::Old,
            Some(last) => {
                let d = rob.ipoc - last;
                if d % step != 0 {
                    self.counters.ipoc_irregular += 1;
                }
                match (d / step).saturating_sub(1) {
                    0 => Sequence::Next,
                    missed => Sequence::Gap { missed },
                }
            }
        };
        if self.exchange.request(sequence, rob.ipoc) {
            self.last_ipoc = Some(rob.ipoc);
            if let Some(d) = rob.delay {
                if !self.seen_delay {
                    self.seen_delay = true;
                    self.counters.controller_delay_first = d;
                }
                self.counters.controller_delay = d;
            }
        }
        Ok(Request {
            rob,
            sequence,
            received_ns: now_ns,
        })
    }

    /// Writes the reply to the pending request with `korr` (in the order of the configured
    /// kind's keys) into `out`; returns the IPOC echoed and the length. A request is answered
    /// once: a second call is [`ReplyError::NoRequest`].
    pub fn reply(&mut self, korr: &[f64; 6], out: &mut [u8]) -> Result<(u64, usize), ReplyError> {
        let sen = &self.config.sen;
        self.exchange.answer(|ipoc| write_sen(sen, ipoc, korr, out))
    }
}

impl servo_udp_host::HostProtocol for RsiHost {
    type Request = Request;
    type ParseError = ParseError;
    type WriteError = crate::error::WriteError;
    type Counters = HostCounters;

    fn on_datagram(&mut self, now_ns: u64, datagram: &[u8]) -> Result<Request, ParseError> {
        RsiHost::on_datagram(self, now_ns, datagram)
    }

    fn is_fresh(request: &Request) -> bool {
        request.sequence.is_fresh()
    }

    fn counters(&self) -> HostCounters {
        RsiHost::counters(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::Pose;
    use crate::rob::write_rob;
    use crate::sen::parse_sen;

    fn rob(ipoc: u64, delay: u64) -> Vec<u8> {
        let m = RobMsg {
            ipoc,
            rist: Pose::from_array([1.0, 2.0, 3.0, 0.0, 90.0, 0.0]),
            delay: Some(delay),
            ..Default::default()
        };
        let mut buf = vec![0u8; 512];
        let n = write_rob(&m, 4, &mut buf).unwrap();
        buf.truncate(n);
        buf
    }

    #[test]
    fn the_reply_echoes_the_request_and_is_sent_once() {
        let mut h = RsiHost::new(HostConfig::cartesian(RsiCycle::Ms4)).unwrap();
        let r = h.on_datagram(10, &rob(1000, 0)).unwrap();
        assert_eq!(r.sequence, Sequence::First);
        assert_eq!(r.rob.ipoc, 1000);
        let mut out = [0u8; 512];
        let (ipoc, n) = h.reply(&[0.5, 0.0, 0.0, 0.0, 0.0, 0.0], &mut out).unwrap();
        assert_eq!(ipoc, 1000);
        let back = parse_sen(&h.config().sen, &out[..n]).unwrap();
        assert_eq!(back.ipoc, 1000);
        assert_eq!(back.korr[0], Some(0.5));
        assert_eq!(h.reply(&[0.0; 6], &mut out), Err(ReplyError::NoRequest));
    }

    #[test]
    fn gaps_repeats_and_old_ipocs_are_counted() {
        let mut h = RsiHost::new(HostConfig::cartesian(RsiCycle::Ms4)).unwrap();
        let mut out = [0u8; 512];
        h.on_datagram(0, &rob(100, 5)).unwrap();
        assert_eq!(
            h.on_datagram(0, &rob(104, 5)).unwrap().sequence,
            Sequence::Next
        );
        assert_eq!(
            h.on_datagram(0, &rob(116, 7)).unwrap().sequence,
            Sequence::Gap { missed: 2 }
        );
        assert_eq!(
            h.on_datagram(0, &rob(116, 7)).unwrap().sequence,
            Sequence::Repeated
        );
        assert_eq!(
            h.on_datagram(0, &rob(108, 7)).unwrap().sequence,
            Sequence::Old
        );
        h.reply(&[0.0; 6], &mut out).unwrap();
        assert_eq!(
            h.on_datagram(0, &rob(122, 9)).unwrap().sequence,
            Sequence::Next,
            "6 is one step and a half: rounded down, counted irregular"
        );
        assert!(h.on_datagram(0, b"<Rob>").is_err());
        let c = h.counters();
        let x = c.exchange;
        assert_eq!(x.datagrams, 7);
        assert_eq!(x.parse_errors, 1);
        assert_eq!(x.requests, 4);
        assert_eq!(x.missed, 2);
        assert_eq!(x.gaps, 1);
        assert_eq!(c.ipoc_irregular, 1);
        assert_eq!(x.repeated, 1);
        assert_eq!(x.old, 1);
        assert_eq!(x.superseded, 2, "100 and 104 were never answered");
        assert_eq!(x.replies, 1);
        assert_eq!(c.controller_delay, 9);
        assert_eq!(c.controller_late_since_start(), 4);
        assert_eq!(h.pending(), Some(122));
    }
}
