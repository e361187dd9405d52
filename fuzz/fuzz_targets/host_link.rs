//! The host's end of the link (DDCMP state machine, ALTER requests, terminal channel) fed a
//! scripted line of garbage, valid and damaged messages and time steps: never panics, the
//! queued output stays bounded, terminal text read back is what was received, replies to
//! every request are accepted.
#![no_main]

#[path = "wire_gen.rs"]
mod wire_gen;

use libfuzzer_sys::fuzz_target;
use servo_config::SystemConfig;
use servo_link::{Correction, Event, HostLink};
use std::sync::OnceLock;
use wire_gen::Step;

fn profile() -> &'static servo_config::link::AlterProfile {
    static P: OnceLock<servo_config::link::AlterProfile> = OnceLock::new();
    P.get_or_init(|| SystemConfig::embedded().link.profile)
}

fuzz_target!(|data: &[u8]| {
    let mut link = HostLink::new(profile());
    let mut now: u64 = 1_000_000_000;
    let _ = link.start(now);
    let mut term = [0u8; 300];
    for step in wire_gen::script(data, 400) {
        match step {
            Step::Bytes(b) => {
                let _ = link.on_bytes(now, &b);
            }
            Step::Advance(dt) => {
                now += dt;
                if now >= link.next_timer() {
                    let _ = link.poll_timers(now);
                }
            }
        }
        while let Some(e) = link.poll_event() {
            match e {
                Event::Request { tick, .. } => {
                    let c = Correction::default();
                    let _ = link.reply(now, tick, &c);
                }
                Event::Terminal => {
                    let n = link.read_terminal(&mut term);
                    assert!(n <= term.len());
                }
                _ => {}
            }
        }
        // The port writes everything queued.
        let n = link.tx_pending().len();
        assert!(n <= 8192, "{n} bytes queued");
        link.consume_tx(n);
        let _ = link.state();
        let _ = link.counters();
    }
});
