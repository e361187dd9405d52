//! The bridge's sink on the cell's tap: each record stamped ([`servo_remote::Sent`]) and put on
//! its key as JSON, telemetry and the arm's state rate-limited to `bridge.telemetry_hz`, frames
//! downscaled to `bridge.frame_width` and JPEG-encoded at `bridge.frames_hz`. Puts drop rather
//! than wait when the network is slow (congestion control `Drop`): a slow desk never holds the
//! tap back, and the tap never holds a publisher of the cell back.

use serde::Serialize;
use servo_config::bridge::BridgeSection;
use servo_messages::{
    ControlTelemetryV1, FrameHeaderV2, LinkCountersV1, PoseSampleV1, RobotStateV1,
};
use servo_remote::{Sent, keys};
use servo_view::{frame::Gray, tap::Sink};
use zenoh::{
    Session, Wait,
    bytes::Encoding,
    pubsub::Publisher,
    qos::{CongestionControl, Priority},
};

/// A rate limit: at most one every `period_ns`.
#[derive(Debug)]
struct Every {
    period_ns: u64,
    next_ns: u64,
}

impl Every {
    fn per_second(hz: f64) -> Self {
        Self {
            period_ns: if hz > 0.0 {
                (1e9 / hz) as u64
            } else {
                u64::MAX
            },
            next_ns: 0,
        }
    }

    fn due(&self, now_ns: u64) -> bool {
        self.period_ns != u64::MAX && now_ns >= self.next_ns
    }

    fn take(&mut self, now_ns: u64) -> bool {
        if !self.due(now_ns) {
            return false;
        }
        // The rate holds on average through a turn's jitter, and after a gap at most one
        // record comes early: missed slots are not made up.
        self.next_ns = self.next_ns.max(now_ns.saturating_sub(self.period_ns)) + self.period_ns;
        true
    }
}

/// Publishes what the tap reads.
pub struct ZenohSink {
    telemetry: Publisher<'static>,
    poses: Publisher<'static>,
    link: Publisher<'static>,
    robot: Publisher<'static>,
    frames: Publisher<'static>,
    telemetry_every: Every,
    robot_every: Every,
    frame_every: Every,
    frame_width: u32,
    jpeg_quality: i32,
    /// Puts the session refused (counted, reported at the end).
    failed: u64,
}

fn publisher(s: &Session, key: String, priority: Priority) -> anyhow::Result<Publisher<'static>> {
    s.declare_publisher(key.clone())
        .congestion_control(CongestionControl::Drop)
        .priority(priority)
        .express(true)
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring the publisher {key}: {e}"))
}

impl ZenohSink {
    pub fn new(s: &Session, cell: &str, b: &BridgeSection) -> anyhow::Result<Self> {
        let p = |leaf: &str, prio| publisher(s, keys::of(cell, leaf), prio);
        Ok(Self {
            telemetry: p("telemetry", Priority::DataHigh)?,
            poses: p("poses", Priority::DataHigh)?,
            link: p("link", Priority::Data)?,
            robot: p("robot_state", Priority::Data)?,
            frames: p("frames_jpeg", Priority::DataLow)?,
            telemetry_every: Every::per_second(b.telemetry_hz),
            robot_every: Every::per_second(b.telemetry_hz),
            frame_every: Every::per_second(b.frames_hz),
            frame_width: b.frame_width,
            jpeg_quality: b.jpeg_quality as i32,
            failed: 0,
        })
    }

    fn put<T: Serialize>(failed: &mut u64, p: &Publisher<'static>, data: T) {
        let bytes = Sent::now(data).to_json();
        if p.put(bytes)
            .encoding(Encoding::APPLICATION_JSON)
            .wait()
            .is_err()
        {
            *failed += 1;
        }
    }
}

impl Sink for ZenohSink {
    fn telemetry(&mut self, s: &ControlTelemetryV1) {
        if self
            .telemetry_every
            .take(servo_remote::records::monotonic_ns())
        {
            Self::put(&mut self.failed, &self.telemetry, *s);
        }
    }

    fn pose(&mut self, s: &PoseSampleV1) {
        Self::put(&mut self.failed, &self.poses, *s);
    }

    fn robot(&mut self, s: &RobotStateV1) {
        if self.robot_every.take(servo_remote::records::monotonic_ns()) {
            Self::put(&mut self.failed, &self.robot, *s);
        }
    }

    fn link(&mut self, s: &LinkCountersV1) {
        Self::put(&mut self.failed, &self.link, *s);
    }

    /// Telemetry leaves within 2 ms of its publication (the page's 10 ms would be half the
    /// 20 ms budget of a remote desk).
    fn max_wait_ms(&self) -> u64 {
        2
    }

    fn wants_frame(&self, now_ns: u64) -> bool {
        self.frame_every.due(now_ns)
    }

    fn frame(&mut self, h: &FrameHeaderV2, payload: &[u8], now_ns: u64) {
        self.frame_every.take(now_ns);
        let factor = (h.width / self.frame_width.max(1)).max(1) as usize;
        let jpeg = Gray::from_frame(
            payload,
            h.width as usize,
            h.height as usize,
            h.stride as usize,
            factor,
        )
        .and_then(|g| g.jpeg(self.jpeg_quality));
        match jpeg {
            Ok(bytes) => {
                if self
                    .frames
                    .put(bytes)
                    .encoding(Encoding::IMAGE_JPEG)
                    .wait()
                    .is_err()
                {
                    self.failed += 1;
                }
            }
            Err(e) => eprintln!("servo-bridge: frame {}: {e:#}", h.sequence),
        }
    }

    fn finish(&mut self) {
        if self.failed > 0 {
            eprintln!("servo-bridge: {} puts refused by the session", self.failed);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rate_limit_keeps_its_period_and_does_not_bunch_up() {
        let mut e = Every::per_second(10.0);
        assert!(e.take(1_000));
        assert!(!e.take(50_000_000));
        assert!(e.take(100_001_000));
        // A long gap: the missed slots are not made up (one early record at most), then the
        // period again.
        assert!(e.take(2_000_000_000));
        assert!(e.take(2_050_000_000));
        assert!(!e.take(2_060_000_000));
        assert!(e.take(2_100_000_000));
        assert!(!e.take(2_150_000_000));
        let off = Every::per_second(0.0);
        assert!(!off.due(u64::MAX - 1));
    }
}
