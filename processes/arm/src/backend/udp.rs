//! A controller on the network: set-points out, joint feedback in, one UDP datagram each per
//! control period, so a lab can run a thin server beside libbarrett on the WAM's PC.
//!
//! # Packet format (version 1, little-endian, no padding)
//!
//! | offset | size | field                                                              |
//! |-------:|-----:|--------------------------------------------------------------------|
//! | 0      | 4    | magic `RGSP` (0x50534752 read as u32)                               |
//! | 4      | 2    | version, 1                                                         |
//! | 6      | 2    | kind: 1 set-points (adapter → controller), 2 feedback (back)      |
//! | 8      | 4    | sequence number of the sender, +1 per packet (wraps)               |
//! | 12     | 4    | set-points: flags, bit 0 = enabled; feedback: the last set-point sequence applied |
//! | 16     | 8    | time of the sender (ns): set-points when computed, feedback when measured |
//! | 24     | …    | per arm, right then left: set-points `q[7] qd[7] hand` (15 f64, 120 bytes); feedback `q[7] qd[7] effort[7] hand` (22 f64, 176 bytes) |
//! | end−4  | 4    | CRC-32 (IEEE 802.3, as zlib's `crc32`) of every byte before it     |
//!
//! Set-point packets are 268 bytes, feedback packets 380. Positions in rad, velocities in
//! rad/s, torques in N m, hands 0 open .. 1 closed.
//!
//! The receiver drops a packet of the wrong size, magic, version or kind, or with a bad CRC
//! (corrupt), and one whose sequence number is not newer than the last accepted (a duplicate
//! or a late packet); of several pending packets the newest counts. Feedback is fresh when a
//! packet was accepted in this period: with none for the watchdog time the control loop holds.

use super::{Backend, BackendCounters};
use crate::control::{ArmFeedback, ArmSetpoint, Feedback, Setpoints};
use crate::track::DOF;
use std::net::{SocketAddr, UdpSocket};

/// `RGSP`.
pub const MAGIC: u32 = u32::from_le_bytes(*b"RGSP");
/// The format version.
pub const VERSION: u16 = 1;
/// Kind of a set-point packet.
pub const KIND_SETPOINTS: u16 = 1;
/// Kind of a feedback packet.
pub const KIND_FEEDBACK: u16 = 2;
const HEADER: usize = 24;
/// Bytes of a set-point packet.
pub const SETPOINT_LEN: usize = HEADER + 2 * 15 * 8 + 4;
/// Bytes of a feedback packet.
pub const FEEDBACK_LEN: usize = HEADER + 2 * 22 * 8 + 4;

/// CRC-32 (IEEE, reflected, as zlib).
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in bytes {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                (c >> 1) ^ 0xEDB8_8320
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// The header fields of a packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PacketHeader {
    /// Kind.
    pub kind: u16,
    /// Sequence number.
    pub seq: u32,
    /// Flags or acknowledged sequence.
    pub aux: u32,
    /// Sender's time (ns).
    pub time_ns: u64,
}

/// Why a packet was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PacketError {
    /// Wrong length for its kind.
    #[error("packet of {0} bytes, expected {1}")]
    Length(usize, usize),
    /// Not this protocol.
    #[error("bad magic or version")]
    Magic,
    /// Another kind than expected.
    #[error("packet kind {0}, expected {1}")]
    Kind(u16, u16),
    /// The checksum does not match.
    #[error("bad checksum")]
    Checksum,
}

fn put_header(buf: &mut [u8], h: &PacketHeader) {
    buf[0..4].copy_from_slice(&MAGIC.to_le_bytes());
    buf[4..6].copy_from_slice(&VERSION.to_le_bytes());
    buf[6..8].copy_from_slice(&h.kind.to_le_bytes());
    buf[8..12].copy_from_slice(&h.seq.to_le_bytes());
    buf[12..16].copy_from_slice(&h.aux.to_le_bytes());
    buf[16..24].copy_from_slice(&h.time_ns.to_le_bytes());
}

fn put_f64s(buf: &mut [u8], at: &mut usize, v: &[f64]) {
    for x in v {
        buf[*at..*at + 8].copy_from_slice(&x.to_le_bytes());
        *at += 8;
    }
}

fn get_f64s(buf: &[u8], at: &mut usize, v: &mut [f64]) {
    for x in v {
        let mut b = [0u8; 8];
        b.copy_from_slice(&buf[*at..*at + 8]);
        *x = f64::from_le_bytes(b);
        *at += 8;
    }
}

fn seal(buf: &mut [u8]) {
    let n = buf.len();
    let c = crc32(&buf[..n - 4]);
    buf[n - 4..].copy_from_slice(&c.to_le_bytes());
}

fn open(buf: &[u8], len: usize, kind: u16) -> Result<PacketHeader, PacketError> {
    if buf.len() != len {
        return Err(PacketError::Length(buf.len(), len));
    }
    let u32_at = |i: usize| u32::from_le_bytes([buf[i], buf[i + 1], buf[i + 2], buf[i + 3]]);
    let c = u32_at(len - 4);
    if crc32(&buf[..len - 4]) != c {
        return Err(PacketError::Checksum);
    }
    if u32_at(0) != MAGIC || u16::from_le_bytes([buf[4], buf[5]]) != VERSION {
        return Err(PacketError::Magic);
    }
    let k = u16::from_le_bytes([buf[6], buf[7]]);
    if k != kind {
        return Err(PacketError::Kind(k, kind));
    }
    let mut t = [0u8; 8];
    t.copy_from_slice(&buf[16..24]);
    Ok(PacketHeader {
        kind: k,
        seq: u32_at(8),
        aux: u32_at(12),
        time_ns: u64::from_le_bytes(t),
    })
}

/// Writes a set-point packet.
pub fn encode_setpoints(seq: u32, time_ns: u64, sp: &Setpoints, out: &mut [u8; SETPOINT_LEN]) {
    put_header(
        out,
        &PacketHeader {
            kind: KIND_SETPOINTS,
            seq,
            aux: sp.enabled as u32,
            time_ns,
        },
    );
    let mut at = HEADER;
    for a in &sp.arms {
        put_f64s(out, &mut at, &a.q);
        put_f64s(out, &mut at, &a.qd);
        put_f64s(out, &mut at, &[a.hand]);
    }
    seal(out);
}

/// Reads a set-point packet.
pub fn decode_setpoints(buf: &[u8]) -> Result<(PacketHeader, Setpoints), PacketError> {
    let h = open(buf, SETPOINT_LEN, KIND_SETPOINTS)?;
    let mut sp = Setpoints {
        enabled: h.aux & 1 != 0,
        ..Default::default()
    };
    let mut at = HEADER;
    for a in &mut sp.arms {
        let mut hand = [0.0];
        get_f64s(buf, &mut at, &mut a.q);
        get_f64s(buf, &mut at, &mut a.qd);
        get_f64s(buf, &mut at, &mut hand);
        a.hand = hand[0];
    }
    Ok((h, sp))
}

/// Writes a feedback packet acknowledging set-point `ack`.
pub fn encode_feedback(
    seq: u32,
    ack: u32,
    time_ns: u64,
    arms: &[ArmFeedback; 2],
    out: &mut [u8; FEEDBACK_LEN],
) {
    put_header(
        out,
        &PacketHeader {
            kind: KIND_FEEDBACK,
            seq,
            aux: ack,
            time_ns,
        },
    );
    let mut at = HEADER;
    for a in arms {
        put_f64s(out, &mut at, &a.q);
        put_f64s(out, &mut at, &a.qd);
        put_f64s(out, &mut at, &a.effort);
        put_f64s(out, &mut at, &[a.hand]);
    }
    seal(out);
}

/// Reads a feedback packet.
pub fn decode_feedback(buf: &[u8]) -> Result<(PacketHeader, [ArmFeedback; 2]), PacketError> {
    let h = open(buf, FEEDBACK_LEN, KIND_FEEDBACK)?;
    let mut arms = [ArmFeedback::default(); 2];
    let mut at = HEADER;
    for a in &mut arms {
        let mut hand = [0.0];
        get_f64s(buf, &mut at, &mut a.q);
        get_f64s(buf, &mut at, &mut a.qd);
        get_f64s(buf, &mut at, &mut a.effort);
        get_f64s(buf, &mut at, &mut hand);
        a.hand = hand[0];
    }
    Ok((h, arms))
}

/// Whether sequence `a` is newer than `b` (wrapping).
pub fn newer(a: u32, b: u32) -> bool {
    (a.wrapping_sub(b) as i32) > 0
}

/// Errors opening the backend's socket.
#[derive(Debug, thiserror::Error)]
pub enum UdpError {
    /// An address does not parse.
    #[error("udp.{key}: `{value}` is not an address host:port")]
    Address {
        /// `controller` or `bind`.
        key: &'static str,
        /// The value.
        value: String,
    },
    /// The socket could not be set up.
    #[error("udp socket ({what}): {source}")]
    Socket {
        /// What failed.
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
}

/// Streams set-points to a controller and reads its feedback (see the module docs).
pub struct UdpBackend {
    socket: UdpSocket,
    controller: SocketAddr,
    seq: u32,
    last_rx: Option<u32>,
    feedback: Feedback,
    counters: BackendCounters,
    tx: [u8; SETPOINT_LEN],
    rx: [u8; 512],
}

impl UdpBackend {
    /// Binds `bind` and streams to `controller`.
    pub fn open(controller: &str, bind: &str) -> Result<Self, UdpError> {
        let controller: SocketAddr = controller.parse().map_err(|_| UdpError::Address {
            key: "controller",
            value: controller.into(),
        })?;
        let bind_addr: SocketAddr = bind.parse().map_err(|_| UdpError::Address {
            key: "bind",
            value: bind.into(),
        })?;
        let socket = UdpSocket::bind(bind_addr).map_err(|source| UdpError::Socket {
            what: "bind",
            source,
        })?;
        socket
            .set_nonblocking(true)
            .map_err(|source| UdpError::Socket {
                what: "non-blocking",
                source,
            })?;
        Ok(UdpBackend {
            socket,
            controller,
            seq: 0,
            last_rx: None,
            feedback: Feedback::default(),
            counters: BackendCounters::default(),
            tx: [0; SETPOINT_LEN],
            rx: [0; 512],
        })
    }

    /// The local address.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }
}

impl Backend for UdpBackend {
    fn name(&self) -> &'static str {
        "udp"
    }

    fn read(&mut self, now_ns: u64) -> Feedback {
        loop {
            match self.socket.recv(&mut self.rx) {
                Ok(n) => match decode_feedback(&self.rx[..n]) {
                    Ok((h, arms)) => {
                        if self.last_rx.is_some_and(|l| !newer(h.seq, l)) {
                            self.counters.stale += 1;
                            continue;
                        }
                        self.last_rx = Some(h.seq);
                        self.counters.received += 1;
                        self.feedback = Feedback {
                            arms,
                            // fresh by its arrival on this clock
                            stamp_ns: now_ns.max(1),
                        };
                    }
                    Err(_) => self.counters.corrupt += 1,
                },
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(_) => {
                    self.counters.errors += 1;
                    break;
                }
            }
        }
        self.feedback
    }

    fn write(&mut self, now_ns: u64, setpoints: &Setpoints) {
        self.seq = self.seq.wrapping_add(1);
        encode_setpoints(self.seq, now_ns, setpoints, &mut self.tx);
        match self.socket.send_to(&self.tx, self.controller) {
            Ok(_) => self.counters.sent += 1,
            Err(_) => self.counters.errors += 1,
        }
    }

    fn counters(&self) -> BackendCounters {
        self.counters
    }
}

/// The set-points of an arm that stays where `f` says it is.
pub fn hold_setpoint(f: &ArmFeedback) -> ArmSetpoint {
    ArmSetpoint {
        q: f.q,
        qd: [0.0; DOF],
        hand: f.hand,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_matches_the_standard_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn packets_round_trip_and_corruption_is_caught() {
        let mut sp = Setpoints {
            enabled: true,
            ..Default::default()
        };
        sp.arms[1].q[6] = -1.25;
        sp.arms[0].hand = 0.5;
        let mut buf = [0u8; SETPOINT_LEN];
        encode_setpoints(7, 99, &sp, &mut buf);
        let (h, back) = decode_setpoints(&buf).unwrap();
        assert_eq!((h.seq, h.time_ns), (7, 99));
        assert_eq!(back, sp);
        for i in [0, 9, 100, SETPOINT_LEN - 1] {
            let mut bad = buf;
            bad[i] ^= 0x10;
            assert!(decode_setpoints(&bad).is_err(), "byte {i}");
        }
        assert_eq!(
            decode_setpoints(&buf[..100]),
            Err(PacketError::Length(100, SETPOINT_LEN))
        );
        let arms = [ArmFeedback {
            hand: 0.25,
            ..Default::default()
        }; 2];
        let mut fb = [0u8; FEEDBACK_LEN];
        encode_feedback(3, 7, 5, &arms, &mut fb);
        assert_eq!(decode_feedback(&fb).unwrap().1, arms);
        assert!(matches!(
            decode_feedback(&buf),
            Err(PacketError::Length(..))
        ));
        assert!(newer(0, u32::MAX) && !newer(5, 5) && !newer(4, 5));
    }
}
