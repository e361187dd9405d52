//! Unit tests of the transport bench's parsing and tables.

use super::*;

#[test]
fn sizes_take_k_and_m_suffixes_and_reject_nonsense() {
    assert_eq!(parse_size("64K"), Ok(65536));
    assert_eq!(parse_size("8M"), Ok(8 << 20));
    assert_eq!(parse_size("1000"), Ok(1000));
    assert!(parse_size("8").unwrap_err().contains("at least"));
    assert!(parse_size("abc").unwrap_err().contains("\"abc\""));
    assert!(parse_size("").is_err());
}

fn row(transport: Transport, wait: WaitMode, bytes: usize, p50_us: f64) -> Row {
    Row {
        transport,
        bytes,
        wait,
        stats: Stats {
            p50_us,
            p99_us: 2.0 * p50_us,
            max_us: 3.0 * p50_us,
            min_us: 0.5 * p50_us,
            mean_us: p50_us,
            count: 10,
        },
    }
}

#[test]
fn the_table_states_both_ratios_per_wait_mode() {
    let t = table(&[
        row(Transport::Iceoryx2, WaitMode::Event, 65536, 10.0),
        row(Transport::Iceoryx2, WaitMode::Event, 8 << 20, 12.0),
        row(Transport::UnixSocket, WaitMode::Event, 8 << 20, 1200.0),
        row(Transport::Iceoryx2, WaitMode::Spin, 65536, 2.0),
        row(Transport::Iceoryx2, WaitMode::Spin, 8 << 20, 2.5),
        row(Transport::UnixSocket, WaitMode::Spin, 8 << 20, 1000.0),
    ]);
    assert!(
        t.contains("event: iceoryx2 p50 at 8388608 B / p50 at 65536 B: 1.20"),
        "{t}"
    );
    assert!(
        t.contains("event: unix-socket p50 / iceoryx2 p50 at 8388608 B: 100.0"),
        "{t}"
    );
    assert!(
        t.contains("spin: iceoryx2 p50 at 8388608 B / p50 at 65536 B: 1.25"),
        "{t}"
    );
    assert!(
        t.contains("spin: unix-socket p50 / iceoryx2 p50 at 8388608 B: 400.0"),
        "{t}"
    );
    // Without a socket row at the largest iceoryx2 size there is no ratio to state.
    let only = table(&[row(Transport::Iceoryx2, WaitMode::Spin, 65536, 2.0)]);
    assert!(!only.contains("target"), "{only}");
}

#[test]
fn json_rows_have_the_issue_fields_and_the_wait_mode() {
    /// The row as an outside reader sees it: the issue's fields and the wait mode.
    #[derive(Debug, serde::Deserialize)]
    #[allow(dead_code)]
    struct Read {
        transport: String,
        bytes: u64,
        p50_us: f64,
        p99_us: f64,
        max_us: f64,
        count: u64,
        wait: String,
    }
    let text =
        serde_json::to_string(&row(Transport::UnixSocket, WaitMode::Spin, 65536, 1.0)).unwrap();
    let v: Read = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}: {text}"));
    assert_eq!(
        (v.transport.as_str(), v.wait.as_str(), v.count),
        ("unix-socket", "spin", 10)
    );
}

#[derive(Debug, clap::Parser)]
struct Cli {
    #[command(subcommand)]
    cmd: super::super::BenchCmd,
}

fn parse(args: &[&str]) -> Result<TransportArgs, clap::Error> {
    use clap::Parser;
    let argv = ["bench", "transport"].iter().chain(args);
    match Cli::try_parse_from(argv)?.cmd {
        super::super::BenchCmd::Transport(a) => Ok(a),
        other => panic!("parsed as {other:?}"),
    }
}

#[test]
fn wait_defaults_to_event_and_takes_a_list() {
    assert_eq!(parse(&[]).unwrap().wait, vec![WaitMode::Event]);
    assert_eq!(
        parse(&["--wait", "spin"]).unwrap().wait,
        vec![WaitMode::Spin]
    );
    assert_eq!(
        parse(&["--wait", "event,spin"]).unwrap().wait,
        vec![WaitMode::Event, WaitMode::Spin]
    );
    let e = parse(&["--wait", "poll"]).unwrap_err().to_string();
    assert!(e.contains("poll") && e.contains("spin"), "{e}");
}
