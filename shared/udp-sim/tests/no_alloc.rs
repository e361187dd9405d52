//! The simulators' loop does not allocate once it runs: servo-udp-sim's [`run`] driving a
//! controller of the test's own for 200 cycles of 1 ms, every message echoed back by a host
//! thread, makes zero allocations between the first cycle and the last under a counting global
//! allocator (the socket, the buffers and the histograms are made before).

use std::net::UdpSocket;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use servo_alloc_count::{Counting, allocations};
use servo_rt::Wake;
use servo_udp_sim::{Ended, ReplyTiming, RunOptions, SimController, run};

#[global_allocator]
static A: Counting = Counting;

const CYCLES: u64 = 200;

#[derive(Debug, Default)]
struct Fake {
    at_start: u64,
    at_end: u64,
    cycles: u64,
    sent: u64,
    replies: u64,
}

impl SimController for Fake {
    type Stop = u64;
    type WriteError = std::convert::Infallible;
    const MESSAGE: &'static str = "the test's message";

    fn start(&mut self, _t0_ns: u64) {
        self.at_start = allocations();
    }

    fn on_reply(&mut self, datagram: &[u8], _now_ns: u64) -> ReplyTiming {
        self.replies += 1;
        match datagram.len() {
            8 => ReplyTiming::OnTime { latency_ns: 1_000 },
            _ => ReplyTiming::Other,
        }
    }

    fn end_cycle(&mut self, _wake: &Wake, _sent_late: bool) -> Option<u64> {
        self.cycles += 1;
        self.at_end = allocations();
        (self.cycles >= CYCLES).then_some(self.cycles)
    }

    fn begin_cycle(
        &mut self,
        _wake: &Wake,
        out: &mut [u8],
    ) -> Result<Option<usize>, std::convert::Infallible> {
        out[..8].copy_from_slice(&self.cycles.to_le_bytes());
        Ok(Some(8))
    }

    fn sent(&mut self, _sent_ns: u64, _wake: &Wake) {
        self.sent += 1;
    }
}

#[test]
fn the_loop_does_not_allocate() {
    let host = UdpSocket::bind("127.0.0.1:0").unwrap();
    host.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
    let to = host.local_addr().unwrap();
    let echo = std::thread::spawn(move || {
        let mut buf = [0u8; 64];
        while let Ok((n, from)) = host.recv_from(&mut buf) {
            let _ = host.send_to(&buf[..n], from);
        }
    });
    let mut sim = Fake::default();
    let opts = RunOptions {
        bind: "127.0.0.1:0".parse().unwrap(),
        to,
        duration: Some(Duration::from_secs(30)),
    };
    let stats = run(
        &mut sim,
        Duration::from_millis(1),
        &opts,
        &AtomicBool::new(false),
    )
    .unwrap();
    assert_eq!(stats.end, Ended::Protocol(CYCLES));
    assert_eq!(sim.at_end - sim.at_start, 0, "the loop allocated");
    assert_eq!(sim.sent, CYCLES, "one message a cycle");
    assert!(sim.replies > CYCLES / 2, "{} replies", sim.replies);
    assert!(stats.timing.reply_latency.count > 0);
    echo.join().unwrap();
}
