//! Arming: whether control's corrections reach the arm. Control starts disarmed (unless
//! `control.arming = "automatic"`): ALTER runs and every request is answered with a zero
//! correction. Armed, the correction is faded in over `safety.ramp_in_s`, linearly in time, so
//! the first ticks carry a small share of what the law asks even when the arm starts 40 mm from
//! the desired pose; disarming fades it out the same way. While the share is 0 the control law
//! is held (no integrator winds up on an error it is not allowed to correct) and restarted from
//! the present when arming begins.
//!
//! The operator's `servo arm` / `servo disarm` reach the control process's IPC thread (the
//! `<prefix>/arming` service), which stores the request in an atomic; the real-time thread reads
//! it once per tick. Real-time contract: no allocation, no lock, no panic.

use std::sync::atomic::{AtomicU32, Ordering};

/// The operator's request, set by the IPC thread, read by the real-time thread.
#[derive(Debug, Default)]
pub struct ArmRequest(AtomicU32);

impl ArmRequest {
    /// A request that starts armed (`automatic`) or disarmed (`operator`).
    pub fn new(armed: bool) -> Self {
        Self(AtomicU32::new(u32::from(armed)))
    }

    pub fn set(&self, armed: bool) {
        self.0.store(u32::from(armed), Ordering::Relaxed);
    }

    pub fn armed(&self) -> bool {
        self.0.load(Ordering::Relaxed) != 0
    }
}

/// Where the fade stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmState {
    /// Zero corrections; the law held.
    Disarmed,
    /// Fading in.
    Arming,
    /// The whole correction.
    Armed,
    /// Fading out.
    Disarming,
}

/// The fade of the correction between disarmed (0) and armed (1).
#[derive(Debug, Clone)]
pub struct Fade {
    share: f64,
    per_tick: f64,
    state: ArmState,
}

/// What one tick's fade says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FadeStep {
    /// The share of the law's correction to send, 0 to 1.
    pub share: f64,
    pub state: ArmState,
    /// The share went up from 0 on this tick: restart the law from the present.
    pub started: bool,
}

impl Fade {
    /// A fade over `ramp_s` at ticks of `tick_s`, starting disarmed.
    pub fn new(ramp_s: f64, tick_s: f64) -> Self {
        let per_tick = if ramp_s > 0.0 && tick_s > 0.0 {
            (tick_s / ramp_s).min(1.0)
        } else {
            1.0
        };
        Self {
            share: 0.0,
            per_tick,
            state: ArmState::Disarmed,
        }
    }

    /// One tick toward `armed`.
    pub fn step(&mut self, armed: bool) -> FadeStep {
        let before = self.share;
        self.share = if armed {
            (self.share + self.per_tick).min(1.0)
        } else {
            (self.share - self.per_tick).max(0.0)
        };
        self.state = match (armed, self.share) {
            (true, s) if s >= 1.0 => ArmState::Armed,
            (true, _) => ArmState::Arming,
            (false, s) if s <= 0.0 => ArmState::Disarmed,
            (false, _) => ArmState::Disarming,
        };
        FadeStep {
            share: self.share,
            state: self.state,
            started: before <= 0.0 && self.share > 0.0,
        }
    }

    pub fn state(&self) -> ArmState {
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_share_ramps_in_over_the_ramp_and_out_again() {
        let mut f = Fade::new(2.0, 0.028);
        assert_eq!(f.state(), ArmState::Disarmed);
        assert_eq!(f.step(false).share, 0.0, "disarmed stays at zero");
        let first = f.step(true);
        assert!(first.started && (first.share - 0.014).abs() < 1e-12);
        let mut ticks = 1;
        while f.step(true).state != ArmState::Armed {
            let s = f.state();
            assert_eq!(s, ArmState::Arming);
            ticks += 1;
            assert!(ticks < 1000);
        }
        // 2 s of 28 ms ticks: 72 (the last one caps at 1).
        assert_eq!(ticks + 1, 72);
        // No tick raises the share by more than one tick's worth.
        let mut g = Fade::new(2.0, 0.028);
        let mut last = 0.0;
        for _ in 0..100 {
            let s = g.step(true).share;
            assert!(s - last <= 0.014 + 1e-12);
            last = s;
        }
        let out = g.step(false);
        assert_eq!(out.state, ArmState::Disarming);
        assert!(!out.started);
        for _ in 0..100 {
            g.step(false);
        }
        assert_eq!(g.state(), ArmState::Disarmed);
    }

    #[test]
    fn no_ramp_arms_at_once() {
        let mut f = Fade::new(0.0, 0.028);
        assert_eq!(f.step(true).state, ArmState::Armed);
        assert_eq!(f.step(false).state, ArmState::Disarmed);
    }

    #[test]
    fn the_request_is_shared_between_threads() {
        let r = ArmRequest::new(false);
        assert!(!r.armed());
        r.set(true);
        assert!(r.armed());
    }
}
