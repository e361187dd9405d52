//! `servo soak`: the simulated system for a long time under a random mix of faults (vision
//! SIGKILLed, SIGSTOPped past the pose timeout, restarted; the simulated VAL II stalled, bytes
//! corrupted, messages duplicated, NAKs forced), then the checks a lab runs before trusting it
//! overnight (see [`checks`]). Writes `soak.json` beside the run's own files; exit code 0 only
//! when every check passes.
//!
//! The faults are a `servo_supervisor::FaultPlan`: a new kind of vision fault is a variant of
//! `servo_supervisor::Fault` and its arm in `Fault::actions`; this command draws from
//! whichever kinds `--faults` names.

mod checks;

use std::{collections::BTreeMap, path::PathBuf, process::ExitCode, time::Duration};

use anyhow::{Context, bail};
use clap::Args;
use rand::{Rng, SeedableRng, rngs::StdRng};
use servo_config::SystemConfig;
use servo_report::soak::{MemoryPoint, SoakCheck, SoakFaults, SoakReport};
use servo_supervisor::{
    Fault, FaultPlan, Mode, Planned, Role, RunOptions, SimFaults, run::MemorySample,
};

use super::demo::{exit_code, run_and_report};

#[derive(Debug, Args)]
pub struct SoakArgs {
    /// Length of the run ("1h", "10m", "90s").
    #[arg(long, default_value = "1h", value_parser = humantime::parse_duration)]
    pub duration: Duration,
    /// Mean time between two process faults (vision or camera).
    #[arg(long, default_value = "30s", value_parser = humantime::parse_duration)]
    pub every: Duration,
    /// Kinds of fault to draw from, comma separated (see `servo soak --help` for the kinds).
    #[arg(
        long = "faults",
        visible_alias = "vision-faults",
        value_delimiter = ',',
        default_value = "kill,stop,restart"
    )]
    pub faults: Vec<Fault>,
    /// Mean time between two stalls of the simulated VAL II (0s: none).
    #[arg(long, default_value = "120s", value_parser = humantime::parse_duration)]
    pub stall_every: Duration,
    /// Ticks each stall lasts.
    #[arg(long, default_value_t = 3)]
    pub stall_ticks: u32,
    /// Probability that a byte the simulator sends is corrupted (0: none).
    #[arg(long, default_value_t = 1e-5)]
    pub corrupt: f64,
    /// Probability that a data message the simulator sends is sent twice (0: none).
    #[arg(long, default_value_t = 1e-3)]
    pub duplicate: f64,
    /// Mean time between two forced NAKs (the simulator damages the host's next message as it
    /// arrives; 0s: none).
    #[arg(long, default_value = "60s", value_parser = humantime::parse_duration)]
    pub nak_every: Duration,
    /// No fault this long after the start and before the end: the run settles first, and the
    /// last fault's effects are over before it ends.
    #[arg(long, default_value = "15s", value_parser = humantime::parse_duration)]
    pub quiet_edge: Duration,
    /// Seed of the fault plan and of the simulator's fault generator.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Folder for soak.json and the run's files.
    #[arg(long, default_value = "out/soak")]
    pub out: PathBuf,
    /// Another configuration than the embedded one.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// One more argument for valii-sim (repeatable), e.g. `--sim-arg=--max-misses=10` to keep
    /// ALTER going through a host that stalls (the misses are still counted and judged).
    #[arg(long, allow_hyphen_values = true)]
    pub sim_arg: Vec<String>,
    #[command(flatten)]
    pub live: super::live::LiveArgs,
}

/// The run's tick period, for turning times into ALTER ticks.
const TICK_S: f64 = 0.028;
/// The shortest quiet edge: start-up (up to 3 s to the first request) and a second of
/// servoing.
const MIN_QUIET_EDGE_S: f64 = 4.0;
/// The shortest stretch with faults, seconds.
const MIN_FAULT_SPAN_S: f64 = 10.0;
/// Memory is judged from this time on (start-up allocations done), seconds; a quarter of a
/// shorter run.
const MEMORY_WARMUP_S: f64 = 30.0;
/// Each process's resident memory is sampled this often, seconds; a twelfth of a shorter run,
/// so that a short soak has enough samples to judge.
const MEMORY_EVERY_S: f64 = 5.0;

pub fn run(a: SoakArgs) -> anyhow::Result<ExitCode> {
    let duration = a.duration.as_secs_f64();
    let quiet = a.quiet_edge.as_secs_f64();
    if quiet < MIN_QUIET_EDGE_S {
        bail!("--quiet-edge: at least {MIN_QUIET_EDGE_S:.0} s (start-up), got {quiet} s");
    }
    if duration < 2.0 * quiet + MIN_FAULT_SPAN_S {
        bail!(
            "--duration: a soak with a quiet edge of {quiet:.0} s needs at least {:.0} s, got {duration:.0} s",
            2.0 * quiet + MIN_FAULT_SPAN_S
        );
    }
    if !(0.0..=0.01).contains(&a.corrupt) {
        bail!(
            "--corrupt: a probability per byte from 0 to 0.01, got {}",
            a.corrupt
        );
    }
    if !(0.0..=0.1).contains(&a.duplicate) {
        bail!(
            "--duplicate: a probability per message from 0 to 0.1, got {}",
            a.duplicate
        );
    }
    if a.faults.is_empty() {
        bail!("--faults: name at least one kind of fault");
    }
    let mut cfg = SystemConfig::load(a.config.as_deref())?;
    cfg.scenario.duration_s = duration;
    let plan = plan(&a, cfg.safety.pose_timeout_s, duration);
    let by_kind: BTreeMap<String, u64> = Fault::all()
        .iter()
        .map(|f| (f.name(), plan.count(*f) as u64))
        .collect();
    let sim = &plan.simulator;
    eprintln!(
        "servo soak: {duration:.0} s, faults {by_kind:?}, {} stalls of {} ticks, {} forced NAKs, corruption {:e} per byte, duplicates {:e} per message, seed {}",
        sim.stall_at.len(),
        a.stall_ticks,
        sim.nak_at.len(),
        a.corrupt,
        a.duplicate,
        a.seed
    );
    let faults = SoakFaults {
        vision_kills: plan.count(Fault::Kill) as u64,
        vision_stops: plan.count(Fault::Stop) as u64,
        vision_restarts: plan.count(Fault::Restart) as u64,
        vision_by_kind: by_kind,
        stalls: sim.stall_at.len() as u64,
        stall_ticks: a.stall_ticks,
        corrupt_per_byte: a.corrupt,
        duplicate_per_message: a.duplicate,
        forced_naks: sim.nak_at.len() as u64,
    };
    let live = a.live.start(&cfg, false)?;
    let options = RunOptions {
        memory_every_s: MEMORY_EVERY_S.min(duration / 12.0),
        live: Some(live.live()),
    };
    let result = run_and_report(cfg, &a.out, Mode::Demo, plan.clone(), &options);
    live.stop();
    let (report, run) = result?;
    let checks = checks::all(&run, &report, &plan, MEMORY_WARMUP_S.min(duration / 4.0))?;
    let pass = checks.iter().all(|c| c.pass);
    println!("servo soak: {}", if pass { "PASS" } else { "FAIL" });
    for c in &checks {
        println!(
            "  {} {:26} {}",
            if c.pass { "PASS" } else { "FAIL" },
            c.kind.name(),
            c.detail
        );
    }
    let soak = SoakReport {
        pass,
        duration_s: duration,
        seed: a.seed,
        faults,
        checks: checks
            .into_iter()
            .map(|c| SoakCheck {
                kind: c.kind,
                name: c.kind.name().to_string(),
                pass: c.pass,
                detail: c.detail,
                value: c.value,
            })
            .collect(),
        memory_kib: memory_points(&run.memory),
        report: report.clone(),
    };
    let path = run.out.join("soak.json");
    servo_report::write_json(&path, &soak)
        .with_context(|| format!("writing {}", path.display()))?;
    println!(
        "  files: {}/soak.json (and the run's report.json, *.hlog, telemetry.csv)",
        run.out.display()
    );
    Ok(if pass {
        exit_code(&report)
    } else {
        ExitCode::FAILURE
    })
}

/// Times at a mean interval `every_s` from the quiet edge to `end_s` (each interval jittered by
/// -40 %..+40 %, the first a fraction `first` of an interval in).
fn times(
    rng: &mut StdRng,
    every_s: f64,
    first: std::ops::Range<f64>,
    (start_s, end_s): (f64, f64),
) -> Vec<f64> {
    let mut v = Vec::new();
    let mut t = start_s + every_s * rng.random_range(first);
    while t < end_s {
        v.push(t);
        t += every_s * rng.random_range(0.6..1.4);
    }
    v
}

/// Draws the faults: process faults at a mean interval `every`, each of a kind drawn from the
/// enabled ones (a stop lasts 2 to 4 pose timeouts); stalls and forced NAKs at their own mean
/// intervals; the simulator's random faults by its own seed.
fn plan(a: &SoakArgs, pose_timeout_s: f64, duration: f64) -> FaultPlan {
    let mut rng = StdRng::seed_from_u64(a.seed);
    let quiet = a.quiet_edge.as_secs_f64();
    let span = (quiet, duration - quiet);
    let vision = times(&mut rng, a.every.as_secs_f64().max(2.0), 0.1..0.6, span)
        .into_iter()
        .map(|at_s| Planned {
            at_s,
            fault: a.faults[rng.random_range(0..a.faults.len())],
            hold_s: pose_timeout_s * rng.random_range(2.0..4.0),
        })
        .collect::<Vec<_>>();
    let ticks = |v: Vec<f64>| v.into_iter().map(|t| (t / TICK_S) as u64).collect();
    let stall_every = a.stall_every.as_secs_f64();
    let stall_at = if stall_every > 0.0 && a.stall_ticks > 0 {
        ticks(times(&mut rng, stall_every, 0.2..0.8, span))
    } else {
        Vec::new()
    };
    let nak_every = a.nak_every.as_secs_f64();
    let nak_at = if nak_every > 0.0 {
        ticks(times(&mut rng, nak_every, 0.2..0.8, span))
    } else {
        Vec::new()
    };
    let simulator = SimFaults {
        stall_at,
        stall_ticks: a.stall_ticks,
        corrupt_per_byte: a.corrupt,
        duplicate_per_message: a.duplicate,
        nak_at,
        seed: Some(a.seed.wrapping_add(1)),
        extra_args: a.sim_arg.clone(),
    };
    FaultPlan::new(vision, simulator)
}

fn memory_points(m: &[MemorySample]) -> BTreeMap<String, Vec<MemoryPoint>> {
    [Role::Control, Role::Camera, Role::Vision, Role::Simulator]
        .iter()
        .map(|role| {
            let v = m
                .iter()
                .filter(|s| s.role == *role)
                .map(|s| (s.t_s, s.pid, s.rss_kib))
                .collect();
            (role.name().to_string(), v)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        soak: SoakArgs,
    }

    fn args(a: &[&str]) -> SoakArgs {
        Cli::parse_from(std::iter::once("soak").chain(a.iter().copied())).soak
    }

    #[test]
    fn faults_stay_between_the_quiet_edges() {
        let a = args(&[
            "--duration",
            "30s",
            "--quiet-edge",
            "5s",
            "--every",
            "4s",
            "--stall-every",
            "6s",
            "--nak-every",
            "6s",
        ]);
        let p = plan(&a, 0.3, 30.0);
        assert!(p.planned().len() >= 3, "{:?}", p.planned());
        for f in p.planned() {
            assert!((5.0..25.0).contains(&f.at_s), "{f:?}");
        }
        for t in p.simulator.stall_at.iter().chain(&p.simulator.nak_at) {
            let s = *t as f64 * TICK_S;
            assert!((5.0..25.0).contains(&s), "tick {t} at {s} s");
        }
        assert!(!p.simulator.stall_at.is_empty() && !p.simulator.nak_at.is_empty());
    }

    #[test]
    fn a_run_too_short_for_its_edges_is_refused_by_name() {
        let e = run(args(&["--duration", "20s", "--quiet-edge", "6s"])).unwrap_err();
        assert!(
            e.to_string().contains("--duration") && e.to_string().contains("at least 22 s"),
            "{e}"
        );
        let e = run(args(&["--duration", "1m", "--quiet-edge", "1s"])).unwrap_err();
        assert!(e.to_string().contains("--quiet-edge"), "{e}");
    }
}
