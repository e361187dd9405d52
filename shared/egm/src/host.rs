//! The host's side of EGM, sans I/O: take each `EgmRobot` datagram, tell a new request from a
//! repeated or old one by its header's `seqno` (which wraps at 2^32), count the controller
//! cycles never seen, and write the reply: an `EgmSensor` pose target, or an
//! `EgmSensorPathCorr`.
//!
//! EGM has no echo: the controller takes the newest message it has at each cycle. Our reply's
//! header still names the request it answers (its `seqno` and `tm` copied), which a capture or
//! our simulator uses to pair them; a controller does not read them.
//!
//! Each request is answered at most once; a newer request replaces an unanswered one (counted
//! as superseded). Real time: after [`EgmHost::new`] nothing allocates, blocks or panics.

use servo_udp_host::{Exchange, ExchangeCounts};

use crate::error::{ParseError, ReplyError};
use crate::robot::{RobotMsg, parse_robot};
use crate::sensor::SensorWriter;
use crate::values::{MciState, PathCorr, PoseTarget};

/// How a request's seqno relates to the last one seen (it wraps at 2^32).
pub type Sequence = servo_udp_host::Sequence<u32>;

/// One message from the controller and how it fits the sequence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Request {
    pub robot: RobotMsg,
    pub seqno: u32,
    pub sequence: Sequence,
    /// When it was taken in (CLOCK_MONOTONIC ns, the caller's clock).
    pub received_ns: u64,
}

/// The host's counters, cumulative since start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct HostCounters {
    /// Datagrams, unreadable ones (or without a header seqno), fresh requests, seqno gaps and
    /// the cycles they missed, repeated and old seqnos, superseded requests, replies
    /// (servo-udp-host's bookkeeping).
    pub exchange: ExchangeCounts,
    /// Fresh requests whose mciState was not MCI_RUNNING (EGM stopped or in error).
    pub not_running: u64,
}

/// The host's protocol state.
#[derive(Debug)]
pub struct EgmHost {
    writer: SensorWriter,
    last_seqno: Option<u32>,
    /// The fresh request not yet answered (its seqno and tm) and the counts.
    exchange: Exchange<(u32, u32)>,
    not_running: u64,
}

impl Default for EgmHost {
    fn default() -> Self {
        Self::new()
    }
}

impl EgmHost {
    pub fn new() -> Self {
        Self {
            writer: SensorWriter::new(),
            last_seqno: None,
            exchange: Exchange::new(),
            not_running: 0,
        }
    }

    pub fn counters(&self) -> HostCounters {
        HostCounters {
            exchange: self.exchange.counts(),
            not_running: self.not_running,
        }
    }

    /// The seqno of the request waiting for its reply, if any.
    pub fn pending(&self) -> Option<u32> {
        self.exchange.pending().map(|p| p.0)
    }

    /// Takes one datagram from the controller, received at `now_ns`. A request must carry a
    /// header seqno.
    pub fn on_datagram(&mut self, now_ns: u64, datagram: &[u8]) -> Result<Request, ParseError> {
        let parsed = parse_robot(datagram).and_then(|r| match r.header.seqno {
            Some(s) => Ok((r, s)),
            None => Err(ParseError::Missing {
                field: "header.seqno",
            }),
        });
        let (robot, seqno) = self.exchange.datagram(parsed)?;
        let sequence = match self.last_seqno {
            None => Sequence::First,
            Some(last) => match seqno.wrapping_sub(last) {
                0 => Sequence::Repeated,
                1 => Sequence::Next,
                d if d < 1 << 31 => Sequence::Gap { missed: d - 1 },
                _ => Sequence::Old,
            },
        };
        if self
            .exchange
            .request(sequence, (seqno, robot.header.tm.unwrap_or(0)))
        {
            if robot.mci_state != Some(MciState::Running) {
                self.not_running += 1;
            }
            self.last_seqno = Some(seqno);
        }
        Ok(Request {
            robot,
            seqno,
            sequence,
            received_ns: now_ns,
        })
    }

    /// Writes the `EgmSensor` pose target answering the pending request into `out`; returns
    /// the seqno answered and the length. A request is answered once.
    pub fn reply_pose(
        &mut self,
        target: &PoseTarget,
        speed: Option<&[f64; 6]>,
        out: &mut [u8],
    ) -> Result<(u32, usize), ReplyError> {
        let writer = &mut self.writer;
        let ((seqno, _), n) = self
            .exchange
            .answer(|(seqno, tm)| writer.pose_target(seqno, tm, target, speed, out))?;
        Ok((seqno, n))
    }

    /// Writes the `EgmSensorPathCorr` answering the pending request into `out`.
    pub fn reply_path_corr(
        &mut self,
        corr: &PathCorr,
        out: &mut [u8],
    ) -> Result<(u32, usize), ReplyError> {
        let writer = &mut self.writer;
        let ((seqno, _), n) = self
            .exchange
            .answer(|(seqno, tm)| writer.path_correction(seqno, tm, corr, out))?;
        Ok((seqno, n))
    }
}

/// The generic driver's view of the host: `EgmRobot` in, the seqno's sequence.
impl servo_udp_host::HostProtocol for EgmHost {
    type Counters = HostCounters;
    type ParseError = ParseError;

    fn counters(&self) -> HostCounters {
        EgmHost::counters(self)
    }

    type Request = Request;

    fn is_fresh(r: &Request) -> bool {
        r.sequence.is_fresh()
    }

    type WriteError = crate::error::WriteError;

    fn on_datagram(&mut self, now_ns: u64, datagram: &[u8]) -> Result<Request, ParseError> {
        EgmHost::on_datagram(self, now_ns, datagram)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::RobotWriter;
    use crate::sensor::parse_sensor;
    use crate::values::{Header, MessageType};

    fn robot(seqno: u32) -> Vec<u8> {
        let m = RobotMsg {
            header: Header {
                seqno: Some(seqno),
                tm: Some(seqno.wrapping_mul(4)),
                mtype: MessageType::Data,
            },
            mci_state: Some(MciState::Running),
            ..Default::default()
        };
        let mut buf = vec![0u8; 256];
        let n = RobotWriter::new().write(&m, &mut buf).unwrap();
        buf.truncate(n);
        buf
    }

    const T: PoseTarget = PoseTarget {
        pos_mm: [500.0, 0.0, 800.0],
        orient: [0.0, 0.0, 1.0, 0.0],
    };

    #[test]
    fn the_reply_names_the_request_and_is_sent_once() {
        let mut h = EgmHost::new();
        let r = h.on_datagram(10, &robot(7)).unwrap();
        assert_eq!((r.seqno, r.sequence), (7, Sequence::First));
        let mut out = [0u8; 256];
        let (s, n) = h.reply_pose(&T, None, &mut out).unwrap();
        assert_eq!(s, 7);
        let back = parse_sensor(&out[..n]).unwrap();
        assert_eq!(back.header.seqno, Some(7));
        assert_eq!(back.header.tm, Some(28));
        assert_eq!(
            back.planned.unwrap().cartesian.unwrap().pos,
            Some([500.0, 0.0, 800.0])
        );
        assert_eq!(h.reply_pose(&T, None, &mut out), Err(ReplyError::NoRequest));
    }

    #[test]
    fn gaps_repeats_old_and_wrapping_seqnos_are_counted() {
        let mut h = EgmHost::new();
        let mut out = [0u8; 256];
        h.on_datagram(0, &robot(u32::MAX - 1)).unwrap();
        assert_eq!(
            h.on_datagram(0, &robot(u32::MAX)).unwrap().sequence,
            Sequence::Next
        );
        assert_eq!(
            h.on_datagram(0, &robot(0)).unwrap().sequence,
            Sequence::Next,
            "wraps"
        );
        assert_eq!(
            h.on_datagram(0, &robot(3)).unwrap().sequence,
            Sequence::Gap { missed: 2 }
        );
        assert_eq!(
            h.on_datagram(0, &robot(3)).unwrap().sequence,
            Sequence::Repeated
        );
        assert_eq!(h.on_datagram(0, &robot(1)).unwrap().sequence, Sequence::Old);
        h.reply_pose(&T, None, &mut out).unwrap();
        assert!(h.on_datagram(0, &[0x0a, 0x05]).is_err());
        // No header seqno: not a request.
        assert!(matches!(
            h.on_datagram(0, &[0x0a, 0x00]),
            Err(ParseError::Missing {
                field: "header.seqno"
            })
        ));
        let c = h.counters();
        let x = c.exchange;
        assert_eq!(x.datagrams, 8);
        assert_eq!(x.parse_errors, 2);
        assert_eq!(x.requests, 4);
        assert_eq!((x.gaps, x.missed), (1, 2));
        assert_eq!((x.repeated, x.old), (1, 1));
        assert_eq!(x.superseded, 3);
        assert_eq!(x.replies, 1);
        assert_eq!(c.not_running, 0);
        assert_eq!(h.pending(), None);
    }
}
