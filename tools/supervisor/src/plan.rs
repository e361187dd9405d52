//! The faults a run carries out on purpose: the SIGKILLs of `servo demo --kill-vision`, and the
//! random mix of `servo soak` (vision killed, stopped past the pose timeout, restarted; the
//! simulated VAL II stalled, its bytes corrupted, its messages duplicated, NAKs forced).
//!
//! A [`FaultPlan`] is a timeline of [`Action`]s; the run loop asks [`FaultPlan::due`] each turn
//! for what is due by now and carries it out. The link faults are the simulator's to carry out:
//! [`SimFaults`] is what valii-sim is told at its start.
//!
//! Adding a kind of fault is one variant of [`Fault`] and one arm of [`Fault::actions`].

use crate::procs::Role;

/// A fault the supervisor does to a process at a planned time (`servo soak --faults`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, clap::ValueEnum)]
pub enum Fault {
    /// SIGKILL vision; the supervisor restarts it with back-off.
    Kill,
    /// SIGSTOP vision, SIGCONT after the fault's hold (past the pose timeout, so control holds).
    Stop,
    /// Restart vision as `servo restart vision` does.
    Restart,
    /// SIGKILL the camera; the supervisor restarts it with back-off, control holds meanwhile.
    KillCamera,
}

impl Fault {
    /// Every kind, in the order reports list them.
    pub fn all() -> &'static [Fault] {
        <Fault as clap::ValueEnum>::value_variants()
    }

    /// The word used on the command line and in reports (the variant's name in kebab case).
    pub fn name(self) -> String {
        clap::ValueEnum::to_possible_value(&self)
            .map(|v| v.get_name().to_string())
            .unwrap_or_default()
    }

    /// What carrying out the fault at `at_s` is, with `hold_s` for the faults that last.
    fn actions(self, at_s: f64, hold_s: f64) -> Vec<(f64, Action)> {
        match self {
            Fault::Kill => vec![(at_s, Action::Kill(Role::Vision))],
            Fault::Stop => vec![
                (at_s, Action::Stop(Role::Vision)),
                (at_s + hold_s, Action::Cont(Role::Vision)),
            ],
            Fault::Restart => vec![(at_s, Action::Restart(Role::Vision))],
            Fault::KillCamera => vec![(at_s, Action::Kill(Role::Camera))],
        }
    }
}

/// One step the supervisor takes on a process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// SIGKILL.
    Kill(Role),
    /// SIGSTOP.
    Stop(Role),
    /// SIGCONT.
    Cont(Role),
    /// Stop it (SIGTERM, then SIGKILL after a grace period) and start it again.
    Restart(Role),
}

impl Action {
    /// The label of the action in plots and logs.
    pub fn label(self) -> &'static str {
        match self {
            Action::Kill(_) => "kill",
            Action::Stop(_) => "stop",
            Action::Cont(_) => "cont",
            Action::Restart(_) => "restart",
        }
    }

    /// The process acted on.
    pub fn role(self) -> Role {
        match self {
            Action::Kill(r) | Action::Stop(r) | Action::Cont(r) | Action::Restart(r) => r,
        }
    }

    /// Vision's poses should be back soon after this action (a kill, a continue, a restart);
    /// the recovery time is measured from it.
    pub fn starts_recovery(self) -> bool {
        !matches!(self, Action::Stop(_))
    }
}

/// One planned fault.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Planned {
    /// Run seconds.
    pub at_s: f64,
    pub fault: Fault,
    /// How long a lasting fault lasts, seconds (a stop's time until SIGCONT); unused by the
    /// others.
    pub hold_s: f64,
}

/// The faults valii-sim carries out on the link (its command-line options).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SimFaults {
    /// Ticks at which the simulated VAL II stalls.
    pub stall_at: Vec<u64>,
    /// Ticks each stall lasts.
    pub stall_ticks: u32,
    /// Probability that a byte it sends is corrupted.
    pub corrupt_per_byte: f64,
    /// Probability that a data message it sends is sent twice.
    pub duplicate_per_message: f64,
    /// Ticks at which it damages the host's next message as it arrives (a forced NAK).
    pub nak_at: Vec<u64>,
    /// Seed of its fault generator.
    pub seed: Option<u64>,
    /// Further options, passed as they are.
    pub extra_args: Vec<String>,
}

impl SimFaults {
    /// valii-sim's options for these faults.
    pub fn args(&self) -> Vec<String> {
        let list = |v: &[u64]| v.iter().map(u64::to_string).collect::<Vec<_>>().join(",");
        let mut a: Vec<String> = Vec::new();
        if !self.stall_at.is_empty() {
            a.extend(["--stall-at".into(), list(&self.stall_at)]);
            a.extend(["--stall-ticks".into(), self.stall_ticks.to_string()]);
        }
        if self.corrupt_per_byte > 0.0 {
            a.extend(["--corrupt".into(), self.corrupt_per_byte.to_string()]);
        }
        if self.duplicate_per_message > 0.0 {
            a.extend(["--duplicate".into(), self.duplicate_per_message.to_string()]);
        }
        if !self.nak_at.is_empty() {
            a.extend(["--nak-at".into(), list(&self.nak_at)]);
        }
        if let Some(s) = self.seed {
            a.extend(["--seed".into(), s.to_string()]);
        }
        a.extend(self.extra_args.iter().cloned());
        a
    }
}

/// What a run does to its system on purpose, in time order.
#[derive(Debug, Clone, Default)]
pub struct FaultPlan {
    planned: Vec<Planned>,
    /// Every action of every planned fault, sorted by time (stable: a fault's own order holds).
    timeline: Vec<(f64, Action)>,
    next: usize,
    /// The link faults, carried out by the simulator.
    pub simulator: SimFaults,
}

impl FaultPlan {
    /// A plan of `planned` faults (any order) and the simulator's link faults.
    pub fn new(mut planned: Vec<Planned>, simulator: SimFaults) -> Self {
        planned.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        let mut timeline: Vec<(f64, Action)> = planned
            .iter()
            .flat_map(|p| p.fault.actions(p.at_s, p.hold_s))
            .collect();
        timeline.sort_by(|a, b| a.0.total_cmp(&b.0));
        Self {
            planned,
            timeline,
            next: 0,
            simulator,
        }
    }

    /// `n` faults of one kind spread evenly over `[from_s, to_s]`, each in the middle of its
    /// share (`servo demo --kill-vision N`).
    pub fn spread(fault: Fault, n: u32, from_s: f64, to_s: f64) -> Self {
        let planned = (0..n)
            .map(|i| Planned {
                at_s: from_s + (to_s - from_s) * (f64::from(i) + 0.5) / f64::from(n),
                fault,
                hold_s: 0.0,
            })
            .collect();
        Self::new(planned, SimFaults::default())
    }

    /// The planned faults, in time order.
    pub fn planned(&self) -> &[Planned] {
        &self.planned
    }

    /// How many faults of kind `f` are planned.
    pub fn count(&self, f: Fault) -> usize {
        self.planned.iter().filter(|p| p.fault == f).count()
    }

    /// The actions due by `t_s` and not yet taken, in time order. Each is given once.
    pub fn due(&mut self, t_s: f64) -> impl Iterator<Item = Action> + '_ {
        let start = self.next;
        let end = start
            + self.timeline[start..]
                .iter()
                .take_while(|(at, _)| *at <= t_s)
                .count();
        self.next = end;
        self.timeline[start..end].iter().map(|(_, a)| *a)
    }

    /// Actions still to come.
    pub fn remaining(&self) -> usize {
        self.timeline.len() - self.next
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(at_s: f64, fault: Fault, hold_s: f64) -> Planned {
        Planned {
            at_s,
            fault,
            hold_s,
        }
    }

    #[test]
    fn due_gives_each_action_once_in_time_order() {
        let mut p = FaultPlan::new(
            vec![
                at(10.0, Fault::Restart, 0.0),
                at(2.0, Fault::Stop, 5.0),
                at(5.0, Fault::Kill, 0.0),
            ],
            SimFaults::default(),
        );
        assert_eq!(p.due(1.9).count(), 0);
        assert_eq!(p.due(2.0).collect::<Vec<_>>(), [Action::Stop(Role::Vision)]);
        assert_eq!(p.due(2.5).count(), 0, "nothing twice");
        // The kill at 5 s comes before the stop's SIGCONT at 7 s, both taken by 8 s.
        assert_eq!(
            p.due(8.0).collect::<Vec<_>>(),
            [Action::Kill(Role::Vision), Action::Cont(Role::Vision)]
        );
        assert_eq!(p.remaining(), 1);
        assert_eq!(
            p.due(f64::INFINITY).collect::<Vec<_>>(),
            [Action::Restart(Role::Vision)]
        );
        assert_eq!(p.remaining(), 0);
        assert_eq!(p.due(f64::INFINITY).count(), 0);
    }

    #[test]
    fn a_late_turn_takes_everything_it_missed() {
        let mut p = FaultPlan::spread(Fault::Kill, 4, 0.0, 8.0);
        let times: Vec<f64> = p.planned().iter().map(|f| f.at_s).collect();
        assert_eq!(times, [1.0, 3.0, 5.0, 7.0]);
        assert_eq!(p.due(6.0).count(), 3);
        assert_eq!(p.due(100.0).count(), 1);
    }

    #[test]
    fn counts_and_labels() {
        let p = FaultPlan::new(
            vec![
                at(1.0, Fault::Stop, 1.0),
                at(2.0, Fault::Stop, 1.0),
                at(3.0, Fault::Kill, 0.0),
            ],
            SimFaults::default(),
        );
        assert_eq!(p.count(Fault::Stop), 2);
        assert_eq!(p.count(Fault::Kill), 1);
        assert_eq!(p.count(Fault::Restart), 0);
        assert!(!Action::Stop(Role::Vision).starts_recovery());
        assert!(Action::Cont(Role::Vision).starts_recovery());
        assert_eq!(Action::Restart(Role::Vision).label(), "restart");
        // Every kind has its own name on the command line, and the name reads back as the kind.
        let names: Vec<String> = Fault::all().iter().map(|f| f.name()).collect();
        assert_eq!(&names[..3], ["kill", "stop", "restart"]);
        for (f, n) in Fault::all().iter().zip(&names) {
            assert_eq!(<Fault as clap::ValueEnum>::from_str(n, false), Ok(*f));
        }
    }

    #[test]
    fn no_plan_does_nothing() {
        let mut p = FaultPlan::spread(Fault::Kill, 0, 0.0, 10.0);
        assert!(p.planned().is_empty());
        assert_eq!(p.due(f64::INFINITY).count(), 0);
        assert!(FaultPlan::default().simulator.args().is_empty());
    }

    #[test]
    fn the_simulators_faults_become_its_options() {
        let s = SimFaults {
            stall_at: vec![100, 250],
            stall_ticks: 3,
            corrupt_per_byte: 1e-5,
            duplicate_per_message: 0.0,
            nak_at: vec![7],
            seed: Some(12),
            extra_args: vec!["--max-misses=10".into()],
        };
        assert_eq!(
            s.args(),
            [
                "--stall-at",
                "100,250",
                "--stall-ticks",
                "3",
                "--corrupt",
                "0.00001",
                "--nak-at",
                "7",
                "--seed",
                "12",
                "--max-misses=10"
            ]
        );
    }
}
