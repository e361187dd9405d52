//! `servo jitter --serial` against a pseudo-terminal on which this test plays the VAL II:
//! DDCMP data messages carrying ALT_REQ every 28 ms (absolute deadlines), one tick number
//! skipped. The listener answers nothing and reports the period, its jitter and the skip.

use std::{
    fs::File,
    io::Write,
    os::fd::FromRawFd,
    process::Command,
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    },
    time::Duration,
};

use servo_link::{alter::AltReq, frame::encode_data};
use servo_rt::PeriodicTimer;

/// A raw-mode pty: (master, slave path, slave fd kept open).
fn pty() -> (File, String, File) {
    let (mut master, mut slave) = (0, 0);
    let mut name = [0 as libc::c_char; 128];
    // SAFETY: valid out-pointers; `name` has room for any pty path.
    let rc = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            name.as_mut_ptr(),
            std::ptr::null(),
            std::ptr::null(),
        )
    };
    assert_eq!(rc, 0, "openpty");
    // SAFETY: `slave` is an open tty; `t` is initialised by tcgetattr.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        libc::tcgetattr(slave, &mut t);
        libc::cfmakeraw(&mut t);
        libc::tcsetattr(slave, libc::TCSANOW, &t);
    }
    // SAFETY: NUL-terminated by openpty.
    let path = unsafe { std::ffi::CStr::from_ptr(name.as_ptr()) }
        .to_string_lossy()
        .into_owned();
    // SAFETY: fresh descriptors owned from here on.
    unsafe { (File::from_raw_fd(master), path, File::from_raw_fd(slave)) }
}

#[test]
fn measures_the_request_period_and_the_skipped_tick_without_answering() {
    let (mut master, path, _slave) = pty();
    let stop = Arc::new(AtomicBool::new(false));
    let stop_w = stop.clone();
    let writer = std::thread::spawn(move || {
        let mut timer = PeriodicTimer::new(Duration::from_millis(28)).expect("timer");
        let mut frame = [0u8; 64];
        let mut tick: u16 = 100;
        let mut sent = 0u32;
        while !stop_w.load(Ordering::Relaxed) && sent < 200 {
            timer.wait().expect("wait");
            tick = tick.wrapping_add(if sent == 20 { 2 } else { 1 }); // tick 121 never comes
            let req = AltReq {
                tick,
                mode: 1,
                status: 0,
                misses: 0,
            }
            .encode();
            let n = encode_data(&mut frame, 0, 0, (sent % 256) as u8, 1, &req).expect("frame");
            if master.write_all(&frame[..n]).is_err() {
                break;
            }
            sent += 1;
        }
        sent
    });
    let out = Command::new(env!("CARGO_BIN_EXE_servo"))
        .args(["jitter", "--serial", &path, "--duration-s", "1.5", "--json"])
        .output()
        .expect("run servo jitter --serial");
    stop.store(true, Ordering::Relaxed);
    let sent = writer.join().expect("writer");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: SerialJson = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "not the JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    });
    let requests = v.requests;
    // About 54 in 1.5 s; a busy machine may hand over a backlog the writer queued before the
    // command opened the line, never more than was sent. The period itself is judged below.
    assert!(
        (30..=u64::from(sent)).contains(&requests),
        "{requests} requests in 1.5 s at 28 ms, {sent} sent: {v:?}"
    );
    assert_eq!(v.skipped_ticks, 1, "{v:?}");
    assert_eq!(v.bad_frames, 0, "{v:?}");
    let p50 = v.period_p50_us;
    assert!(
        (24_000.0..=32_000.0).contains(&p50),
        "period p50 {p50} us, expected about 28000: {v:?}"
    );
    assert!(v.jitter_p50_us < 4000.0, "{v:?}");
}

/// `servo jitter --serial --json`, as its readers see it (the fields this test reads).
#[derive(Debug, serde::Deserialize)]
struct SerialJson {
    requests: u64,
    skipped_ticks: u64,
    bad_frames: u64,
    period_p50_us: f64,
    jitter_p50_us: f64,
}
