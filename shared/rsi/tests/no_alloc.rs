//! The host's hot path does not allocate: after construction, a thousand cycles (the
//! controller's message written and parsed, the request classified, the reply written and read
//! back by the controller's side) and a hundred over UDP loopback through [`UdpHost`] run with
//! zero allocations under a counting global allocator. And the reason this crate has its own
//! scanner: quick-xml's slice reader allocates for every document.

use std::net::UdpSocket;

use servo_alloc_count::{Counting, allocations_in};
use servo_rsi::{
    HostConfig, Joints, Pose, RobMsg, RsiCycle, RsiHost, UdpHost, parse_rob, parse_sen, write_rob,
};

#[global_allocator]
static A: Counting = Counting;

fn rob(ipoc: u64) -> RobMsg {
    RobMsg {
        ipoc,
        rist: Pose::from_array([445.0, 0.0, 890.0, 180.0, 0.0, -180.0]),
        rsol: Some(Pose::from_array([445.0, 0.0, 890.0, 180.0, 0.0, -180.0])),
        aipos: Some(Joints([0.0, -90.0, 90.0, 0.0, 90.0, 0.0])),
        delay: Some(ipoc % 7),
    }
}

#[test]
fn host_cycles_do_not_allocate() {
    let mut host = RsiHost::new(HostConfig::cartesian(RsiCycle::Ms4)).unwrap();
    let sen = host.config().sen.clone();
    let mut to_host = [0u8; 2048];
    let mut to_ctl = [0u8; 2048];
    let mut cycle = |k: u64, host: &mut RsiHost| {
        let n = write_rob(&rob(1000 + 4 * k), 4, &mut to_host).unwrap();
        let req = host.on_datagram(k, &to_host[..n]).unwrap();
        assert_eq!(parse_rob(&to_host[..n]).unwrap().ipoc, req.rob.ipoc);
        let korr = [0.01 * k as f64, 0.0, -0.5, 0.0, 0.001, 0.0];
        let (ipoc, m) = host.reply(&korr, &mut to_ctl).unwrap();
        let back = parse_sen(&sen, &to_ctl[..m]).unwrap();
        assert_eq!(back.ipoc, ipoc);
    };
    cycle(0, &mut host);
    let n = allocations_in(|| {
        for k in 1..1001 {
            cycle(k, &mut host);
        }
    });
    assert_eq!(n, 0, "allocations in 1000 host cycles");
    assert_eq!(host.counters().exchange.replies, 1001);
}

#[test]
fn udp_host_recv_and_reply_do_not_allocate() {
    let mut host = UdpHost::bind(
        "127.0.0.1:0".parse().unwrap(),
        HostConfig::cartesian(RsiCycle::Ms4),
    )
    .unwrap();
    let addr = host.local_addr().unwrap();
    let ctl = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut out = vec![0u8; 2048];
    let mut back = vec![0u8; 2048];
    let mut cycle = |k: u64, host: &mut UdpHost| {
        let n = write_rob(&rob(4 * k), 4, &mut out).unwrap();
        ctl.send_to(&out[..n], addr).unwrap();
        let deadline = servo_rt::monotonic_ns() + 2_000_000_000;
        let req = host.recv(deadline).unwrap().expect("request within 2 s");
        assert_eq!(req.rob.ipoc, 4 * k);
        host.reply(&[0.1, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        let (m, _) = ctl.recv_from(&mut back).unwrap();
        assert!(m > 0);
    };
    cycle(0, &mut host);
    let n = allocations_in(|| {
        for k in 1..101 {
            cycle(k, &mut host);
        }
        // A deadline reached with nothing to read does not allocate either.
        assert!(
            host.recv(servo_rt::monotonic_ns() + 1_000_000)
                .unwrap()
                .is_none()
        );
    });
    assert_eq!(n, 0, "allocations in 100 UDP cycles");
    assert_eq!(host.counters().sent, 101);
}

/// Pins the reason for `servo_rsi::xml`: if a quick-xml release stops allocating here, its
/// `Reader` could replace the scanner.
#[test]
fn quick_xml_reader_allocates_per_document() {
    let mut buf = [0u8; 1024];
    let n = write_rob(&rob(4), 4, &mut buf).unwrap();
    let doc = &buf[..n];
    let mut events = 0;
    let allocs = allocations_in(|| {
        let mut r = quick_xml::Reader::from_reader(doc);
        while !matches!(r.read_event(), Ok(quick_xml::events::Event::Eof) | Err(_)) {
            events += 1;
        }
    });
    assert!(events > 3);
    assert!(allocs > 0, "quick-xml's slice reader no longer allocates");
}
