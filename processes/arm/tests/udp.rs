//! The udp backend against a fake controller on loopback: set-points arrive intact; feedback
//! is taken when new, and lost, late, duplicated and corrupt packets are dropped and counted;
//! with no valid feedback for the watchdog time the loop holds. The loop runs on a simulated
//! clock; waits on the wall clock only let a datagram cross loopback (generous timeouts, no
//! timing assertions).

use arm::backend::Backend;
use arm::backend::udp::{
    FEEDBACK_LEN, SETPOINT_LEN, UdpBackend, decode_setpoints, encode_feedback,
};
use arm::control::{ArmFeedback, ArmSetpoint, Setpoints};
use arm::rt::{RtLoop, queues};
use arm::settings::ArmSettings;
use robot::RobotModel;
use shared_types::{ArmFault, ArmMode};
use std::net::UdpSocket;
use std::time::{Duration, Instant};

struct Fake {
    socket: UdpSocket,
}

impl Fake {
    fn new() -> Fake {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket
            .set_read_timeout(Some(Duration::from_secs(5)))
            .unwrap();
        Fake { socket }
    }

    fn addr(&self) -> String {
        self.socket.local_addr().unwrap().to_string()
    }

    /// The next set-point packet and who sent it.
    fn receive(&self) -> (Setpoints, std::net::SocketAddr, u32) {
        let mut buf = [0u8; 1024];
        let (n, from) = self.socket.recv_from(&mut buf).expect("a set-point packet");
        assert_eq!(n, SETPOINT_LEN);
        let (h, sp) = decode_setpoints(&buf[..n]).expect("a valid packet");
        (sp, from, h.seq)
    }

    fn packet(&self, seq: u32, q0: f64) -> [u8; FEEDBACK_LEN] {
        let mut arms = [ArmFeedback::default(); 2];
        arms[0].q[0] = q0;
        arms[1].hand = 0.5;
        let mut p = [0u8; FEEDBACK_LEN];
        encode_feedback(seq, 0, 1000 + seq as u64, &arms, &mut p);
        p
    }

    fn send(&self, to: std::net::SocketAddr, p: &[u8]) {
        self.socket.send_to(p, to).unwrap();
    }
}

/// Reads until the counters show `pred`, on the simulated `now`.
fn read_until(
    b: &mut UdpBackend,
    now: u64,
    pred: impl Fn(&arm::backend::BackendCounters) -> bool,
) -> arm::control::Feedback {
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let f = b.read(now);
        if pred(&b.counters()) {
            return f;
        }
        assert!(Instant::now() < deadline, "{:?}", b.counters());
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn feedback_is_taken_once_and_bad_packets_are_dropped() {
    let fake = Fake::new();
    let mut b = UdpBackend::open(&fake.addr(), "127.0.0.1:0").unwrap();
    let mut sp = Setpoints {
        enabled: true,
        ..Default::default()
    };
    sp.arms[1] = ArmSetpoint {
        q: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7],
        qd: [0.0; 7],
        hand: 1.0,
    };
    b.write(5, &sp);
    let (got, adapter, seq) = fake.receive();
    assert_eq!(got, sp);
    assert_eq!(seq, 1);

    // a fresh packet
    let p = fake.packet(1, 0.25);
    fake.send(adapter, &p);
    let f = read_until(&mut b, 100, |c| c.received == 1);
    assert_eq!(
        (f.arms[0].q[0], f.arms[1].hand, f.stamp_ns),
        (0.25, 0.5, 100)
    );

    // duplicated: dropped, the feedback not refreshed
    fake.send(adapter, &p);
    let f = read_until(&mut b, 200, |c| c.stale == 1);
    assert_eq!(f.stamp_ns, 100);

    // late: 3 then 2; 2 is dropped
    let p3 = fake.packet(3, 0.3);
    let p2 = fake.packet(2, 0.2);
    fake.send(adapter, &p3);
    fake.send(adapter, &p2);
    let f = read_until(&mut b, 300, |c| c.received == 2 && c.stale == 2);
    assert_eq!((f.arms[0].q[0], f.stamp_ns), (0.3, 300));

    // corrupt: a flipped bit, a short packet, a set-point packet sent back
    let mut bad = fake.packet(4, 9.0);
    bad[40] ^= 1;
    fake.send(adapter, &bad);
    fake.send(adapter, &fake.packet(5, 9.0)[..100]);
    let mut echo = [0u8; SETPOINT_LEN];
    arm::backend::udp::encode_setpoints(6, 0, &sp, &mut echo);
    fake.send(adapter, &echo);
    let f = read_until(&mut b, 400, |c| c.corrupt == 3);
    assert_eq!(
        (f.arms[0].q[0], f.stamp_ns),
        (0.3, 300),
        "nothing corrupt was taken"
    );

    // lost packets are just absent: the sequence goes on past the gap
    fake.send(adapter, &fake.packet(9, 0.9));
    let f = read_until(&mut b, 500, |c| c.received == 3);
    assert_eq!((f.arms[0].q[0], f.stamp_ns), (0.9, 500));
}

#[test]
fn the_loop_holds_when_the_controller_goes_quiet() {
    let fake = Fake::new();
    let backend = UdpBackend::open(&fake.addr(), "127.0.0.1:0").unwrap();
    let settings = ArmSettings {
        commander: String::new(),
        ..Default::default()
    };
    let model = RobotModel::default_herb();
    let (_cmd, lp_side) = queues();
    let core = arm::process::core(&settings, &model);
    let mut lp = RtLoop::new(core, backend, lp_side, 1);
    let home = [
        model.arm(robot::Side::Right).home,
        model.arm(robot::Side::Left).home,
    ];
    let period = settings.period_ns();
    let mut now = 1_000_000_000u64;
    let mut seq = 0;

    // the controller answers every period: ready
    let mut adapter = None;
    for _ in 0..20 {
        now += period;
        lp.tick(now);
        let (_, from, _) = fake.receive();
        adapter = Some(from);
        seq += 1;
        let mut arms = [ArmFeedback::default(); 2];
        arms[0].q = home[0];
        arms[1].q = home[1];
        let mut p = [0u8; FEEDBACK_LEN];
        encode_feedback(seq, 0, now, &arms, &mut p);
        fake.send(from, &p);
        let want = lp.backend.counters().received + 1;
        let deadline = Instant::now() + Duration::from_secs(5);
        while lp.backend.counters().received < want {
            assert!(Instant::now() < deadline);
            std::thread::sleep(Duration::from_micros(200));
            let _ = lp.backend.read(now);
        }
    }
    let _ = adapter;
    now += period;
    lp.tick(now);
    assert_eq!(lp.core.mode(), ArmMode::Ready);
    assert_eq!(lp.core.setpoints().arms[0].q, home[0]);

    // then nothing more: held within the watchdog time (simulated clock)
    let quiet = now;
    let mut held = None;
    for _ in 0..50 {
        now += period;
        lp.tick(now);
        let _ = fake.receive();
        if lp.core.mode() == ArmMode::Holding {
            held = Some(now - quiet);
            break;
        }
    }
    let held = held.expect("it holds");
    assert!(
        held as f64 <= settings.watchdog_ns() as f64 + 2.0 * period as f64,
        "{held} ns"
    );
    assert_eq!(lp.core.fault(), ArmFault::FeedbackTimeout);
    // the set-points keep streaming, holding the arms where they are
    now += period;
    lp.tick(now);
    let (sp, _, _) = fake.receive();
    assert_eq!(sp.arms[0].q, home[0]);
    assert!(sp.enabled);
}
