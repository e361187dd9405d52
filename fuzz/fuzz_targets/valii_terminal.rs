//! The simulated controller's end (valii-sim core: link, ALTER state machine, terminal
//! commands, miss policy) fed a scripted line from the host side and time steps with ticks:
//! never panics, never queues unbounded output.
#![no_main]

#[path = "wire_gen.rs"]
mod wire_gen;

use libfuzzer_sys::fuzz_target;
use servo_config::SystemConfig;
use std::sync::OnceLock;
use valii_sim::controller::{SimSettings, Valii};
use wire_gen::Step;

fn settings() -> &'static SimSettings {
    static S: OnceLock<SimSettings> = OnceLock::new();
    S.get_or_init(|| {
        let cfg = SystemConfig::embedded();
        let mut sim = cfg.simulator.clone();
        // Faults are the script's job; the wire model stays on (it is what runs).
        sim.faults = Default::default();
        SimSettings {
            profile: cfg.link.profile.clone(),
            sim,
            // The host's limits, only watched (as valii-sim's main does).
            watched: cfg.safety.clone(),
            seed: 7,
        }
    })
}

fuzz_target!(|data: &[u8]| {
    let s = settings();
    let mut v = Valii::new(s).expect("the default start pose is reachable");
    let tick_ns = (s.profile.tick_ms * 1e6) as u64;
    let mut now: u64 = 1_000_000_000;
    let mut next_tick = now + tick_ns;
    v.start(now);
    let mut out = vec![0u8; 4096];
    for step in wire_gen::script(data, 400) {
        match step {
            Step::Bytes(b) => v.on_bytes(now, &b),
            Step::Advance(dt) => {
                let until = now + dt;
                while next_tick <= until {
                    now = next_tick;
                    v.service(now);
                    v.tick(now);
                    next_tick += tick_ns;
                    let _ = v.take_output(now, &mut out);
                }
                now = until;
            }
        }
        v.service(now);
        while v.take_output(now, &mut out) == out.len() {}
        assert!(v.terminal_backlog() <= 8192);
        let _ = (v.phase(), v.counters(), v.link_state(), v.tick_number());
    }
});
