//! The bytes of one message on Zenoh: a fixed, versioned header, then the message itself (its
//! meta block and its element slice, exactly as they lie in shared memory).
//!
//! ```text
//! offset  size  field
//!      0     4  magic "RGZB"
//!      4     2  version (1)
//!      6     2  header length (96)
//!      8    32  wire type name ("StereoFrame", ...), zero-padded ASCII
//!     40     4  meta block size (bytes)
//!     44     4  element size (bytes)
//!     48     8  element count
//!     56     8  link sequence number (1, 2, ... per service and sending bridge)
//!     64     8  sending bridge id (random per process start)
//!     72     8  sending host's boot id (hashed): equal ids share one CLOCK_MONOTONIC
//!     80     8  CLOCK_MONOTONIC ns when the sending bridge took the message
//!     88     8  CLOCK_REALTIME ns (Unix) at the same instant
//!     96        meta block, then elements
//! ```
//!
//! Every integer is little-endian. A peer built from other wire types (another version of
//! `shared_types`) is refused by name and size instead of being misread.

use shared_types::{Header, Topic};

/// The first four bytes of every message.
pub const MAGIC: [u8; 4] = *b"RGZB";
/// The wire version this build speaks.
pub const VERSION: u16 = 1;
/// Bytes of the version-1 header.
pub const HEADER_LEN: usize = 96;
/// Bytes reserved for the wire type name.
pub const TYPE_NAME_LEN: usize = 32;

/// What a service carries, as the wire names it: the topic's type name and its layout sizes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WireType {
    /// The `pipeline.toml` type name, e.g. `StereoFrame`.
    pub name: &'static str,
    /// `size_of` the meta block.
    pub meta_size: usize,
    /// `size_of` one element.
    pub elem_size: usize,
}

impl WireType {
    /// The wire type of topic `T` in this build.
    pub fn of<T: Topic>() -> WireType {
        WireType {
            name: T::KIND.type_name(),
            meta_size: std::mem::size_of::<T::Meta>(),
            elem_size: std::mem::size_of::<T::Elem>(),
        }
    }
}

/// The header fields of one message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WireHeader {
    /// Zero-padded ASCII type name.
    pub type_name: [u8; TYPE_NAME_LEN],
    /// Meta block size the sender's build has.
    pub meta_size: u32,
    /// Element size the sender's build has.
    pub elem_size: u32,
    /// Elements in the message.
    pub elem_count: u64,
    /// 1, 2, 3, ... per service and sending bridge: a gap is a lost message.
    pub link_seq: u64,
    /// Random id of the sending bridge process.
    pub sender_id: u64,
    /// Hashed boot id of the sending host (0: unknown).
    pub boot_id: u64,
    /// Sender's CLOCK_MONOTONIC when it took the message out of shared memory.
    pub sent_mono_ns: u64,
    /// Sender's Unix time at the same instant.
    pub sent_unix_ns: u64,
}

/// Why received bytes were refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// Shorter than the header.
    #[error("truncated message: {len} bytes, the wire header alone takes {HEADER_LEN}")]
    Truncated {
        /// Bytes received.
        len: usize,
    },
    /// Not a bridge message at all.
    #[error("not a regrasp bridge message: magic {found:02x?}, expected {MAGIC:02x?} (\"RGZB\")")]
    Magic {
        /// The first four bytes.
        found: [u8; 4],
    },
    /// Another wire version.
    #[error(
        "wire version {found}, this bridge speaks version {VERSION}: run the same regrasp release on both hosts"
    )]
    Version {
        /// The sender's version.
        found: u16,
    },
    /// A header length version 1 does not have.
    #[error("wire header of {found} bytes, version {VERSION} has {HEADER_LEN}")]
    HeaderLen {
        /// The announced length.
        found: u16,
    },
    /// The peer sends another message type on this key.
    #[error("wire type `{found}`, but this service carries `{expected}`")]
    Type {
        /// The sender's type name.
        found: String,
        /// Ours.
        expected: &'static str,
    },
    /// Same type name, other layout: the hosts were built from different `shared_types`.
    #[error(
        "{what} of {type_name} is {found} bytes on the peer and {expected} bytes here: the hosts run different versions of the wire types"
    )]
    Size {
        /// The type.
        type_name: &'static str,
        /// `meta block` or `element`.
        what: &'static str,
        /// The sender's size.
        found: u64,
        /// Ours.
        expected: u64,
    },
    /// More elements than the local service admits.
    #[error(
        "{count} elements, more than the {max} this service admits (max_elements / [frame] limits)"
    )]
    TooMany {
        /// Announced elements.
        count: u64,
        /// Local maximum.
        max: usize,
    },
    /// The byte count disagrees with the header.
    #[error(
        "{len} bytes, but the header announces {expected} ({HEADER_LEN} header + {meta_size} meta + {count} x {elem_size} elements)"
    )]
    Length {
        /// Bytes received.
        len: usize,
        /// Bytes announced.
        expected: u64,
        /// Announced meta size.
        meta_size: u32,
        /// Announced element count.
        count: u64,
        /// Announced element size.
        elem_size: u32,
    },
}

impl WireHeader {
    /// The type name as text (up to the first zero byte; lossy for non-UTF-8 bytes).
    pub fn type_name(&self) -> String {
        let end = self
            .type_name
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(TYPE_NAME_LEN);
        String::from_utf8_lossy(&self.type_name[..end]).into_owned()
    }

    /// The header of a message of `ty` with `elem_count` elements; the caller sets the rest.
    pub fn new(ty: &WireType, elem_count: usize) -> WireHeader {
        let mut type_name = [0u8; TYPE_NAME_LEN];
        let n = ty.name.len().min(TYPE_NAME_LEN);
        type_name[..n].copy_from_slice(&ty.name.as_bytes()[..n]);
        WireHeader {
            type_name,
            meta_size: ty.meta_size as u32,
            elem_size: ty.elem_size as u32,
            elem_count: elem_count as u64,
            link_seq: 0,
            sender_id: 0,
            boot_id: 0,
            sent_mono_ns: 0,
            sent_unix_ns: 0,
        }
    }

    /// Total bytes of the message this header announces (saturating: a hostile count must not
    /// overflow).
    pub fn message_len(&self) -> u64 {
        (HEADER_LEN as u64 + self.meta_size as u64)
            .saturating_add(self.elem_count.saturating_mul(self.elem_size as u64))
    }

    /// Appends the 96 header bytes to `out`.
    pub fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&VERSION.to_le_bytes());
        out.extend_from_slice(&(HEADER_LEN as u16).to_le_bytes());
        out.extend_from_slice(&self.type_name);
        out.extend_from_slice(&self.meta_size.to_le_bytes());
        out.extend_from_slice(&self.elem_size.to_le_bytes());
        for v in [
            self.elem_count,
            self.link_seq,
            self.sender_id,
            self.boot_id,
            self.sent_mono_ns,
            self.sent_unix_ns,
        ] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }

    /// Reads the header from the start of a message (at least [`HEADER_LEN`] bytes are needed;
    /// the rest is not looked at). Checks magic, version and header length.
    pub fn decode(bytes: &[u8]) -> Result<WireHeader, WireError> {
        if bytes.len() < HEADER_LEN {
            // A short message from another protocol says so by its magic, when it has one.
            if bytes.len() >= 4 && bytes[..4] != MAGIC {
                return Err(WireError::Magic {
                    found: bytes[..4].try_into().expect("4 bytes"),
                });
            }
            return Err(WireError::Truncated { len: bytes.len() });
        }
        let u16_at = |o: usize| u16::from_le_bytes(bytes[o..o + 2].try_into().expect("2 bytes"));
        let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().expect("4 bytes"));
        let u64_at = |o: usize| u64::from_le_bytes(bytes[o..o + 8].try_into().expect("8 bytes"));
        let magic: [u8; 4] = bytes[..4].try_into().expect("4 bytes");
        if magic != MAGIC {
            return Err(WireError::Magic { found: magic });
        }
        let version = u16_at(4);
        if version != VERSION {
            return Err(WireError::Version { found: version });
        }
        let header_len = u16_at(6);
        if header_len as usize != HEADER_LEN {
            return Err(WireError::HeaderLen { found: header_len });
        }
        Ok(WireHeader {
            type_name: bytes[8..8 + TYPE_NAME_LEN]
                .try_into()
                .expect("TYPE_NAME_LEN bytes"),
            meta_size: u32_at(40),
            elem_size: u32_at(44),
            elem_count: u64_at(48),
            link_seq: u64_at(56),
            sender_id: u64_at(64),
            boot_id: u64_at(72),
            sent_mono_ns: u64_at(80),
            sent_unix_ns: u64_at(88),
        })
    }

    /// Checks the header against the local service: same type name and layout sizes, no more
    /// elements than `max_elements`, and `total_len` bytes as announced.
    pub fn check(
        &self,
        expected: &WireType,
        max_elements: usize,
        total_len: usize,
    ) -> Result<(), WireError> {
        let name = self.type_name();
        if name != expected.name {
            return Err(WireError::Type {
                found: name,
                expected: expected.name,
            });
        }
        for (what, found, want) in [
            ("meta block", self.meta_size, expected.meta_size),
            ("element", self.elem_size, expected.elem_size),
        ] {
            if found as usize != want {
                return Err(WireError::Size {
                    type_name: expected.name,
                    what,
                    found: found as u64,
                    expected: want as u64,
                });
            }
        }
        if self.elem_count > max_elements as u64 {
            return Err(WireError::TooMany {
                count: self.elem_count,
                max: max_elements,
            });
        }
        let want = self.message_len();
        if total_len as u64 != want {
            return Err(WireError::Length {
                len: total_len,
                expected: want,
                meta_size: self.meta_size,
                count: self.elem_count,
                elem_size: self.elem_size,
            });
        }
        Ok(())
    }

    /// Nanoseconds to add to the sender's CLOCK_MONOTONIC stamps to express them in ours, given
    /// our boot id and our two clocks now. The same boot means the same clock: 0. Otherwise the
    /// two hosts' Unix clocks (NTP or PTP synchronised, as a lab's are) bridge the two
    /// monotonic clocks, so the link's own time stays in the stamps.
    pub fn clock_offset_ns(&self, local_boot_id: u64, now_mono_ns: u64, now_unix_ns: u64) -> i64 {
        if self.boot_id != 0 && self.boot_id == local_boot_id {
            return 0;
        }
        let ours = now_mono_ns as i128 - now_unix_ns as i128;
        let theirs = self.sent_mono_ns as i128 - self.sent_unix_ns as i128;
        (ours - theirs).clamp(i64::MIN as i128, i64::MAX as i128) as i64
    }
}

/// Moves every set time of `h` (capture, stamps, publish, links) by `offset_ns`; unset ones
/// (0) stay unset.
pub fn rebase(h: &mut Header, offset_ns: i64) {
    if offset_ns == 0 {
        return;
    }
    let shift = |t: &mut u64| {
        if *t != 0 {
            *t = (*t as i128 + offset_ns as i128).clamp(1, u64::MAX as i128) as u64;
        }
    };
    shift(&mut h.capture_ns);
    shift(&mut h.publish_ns);
    for s in h.stamps.iter_mut().chain(h.links.iter_mut()) {
        if s.is_set() {
            shift(&mut s.start_ns);
            shift(&mut s.end_ns);
        }
    }
}

/// A whole message of `T`: header, meta block, elements.
pub fn encode<T: Topic>(mut header: WireHeader, meta: &T::Meta, elems: &[T::Elem]) -> Vec<u8> {
    header.elem_count = elems.len() as u64;
    let mut out = Vec::with_capacity(header.message_len() as usize);
    header.encode(&mut out);
    out.extend_from_slice(meta_bytes::<T>(meta));
    out.extend_from_slice(elem_bytes::<T>(elems));
    out
}

/// The bytes of a meta block.
pub fn meta_bytes<T: Topic>(meta: &T::Meta) -> &[u8] {
    // SAFETY: the meta block is `repr(C)` plain data; it lives in shared memory the OS zeroed
    // and the publisher wrote, so every byte (padding included) is initialised. The slice
    // borrows `meta` and covers exactly its size.
    unsafe {
        std::slice::from_raw_parts(
            (meta as *const T::Meta).cast::<u8>(),
            std::mem::size_of::<T::Meta>(),
        )
    }
}

/// The bytes of an element slice.
pub fn elem_bytes<T: Topic>(elems: &[T::Elem]) -> &[u8] {
    // SAFETY: `T::Elem: Pod` (plain data without invalid bit patterns); the slice borrows
    // `elems` and covers exactly its bytes.
    unsafe { std::slice::from_raw_parts(elems.as_ptr().cast::<u8>(), std::mem::size_of_val(elems)) }
}

/// The bytes of an element slice, writable (to fill a loaned sample straight from the wire).
pub fn elem_bytes_mut<T: Topic>(elems: &mut [T::Elem]) -> &mut [u8] {
    let len = std::mem::size_of_val(elems);
    // SAFETY: `T::Elem: Pod`, so any bytes written make valid elements; the slice borrows
    // `elems` mutably and covers exactly its bytes.
    unsafe { std::slice::from_raw_parts_mut(elems.as_mut_ptr().cast::<u8>(), len) }
}

/// A meta block from its bytes (`bytes.len()` must be its size: checked by [`WireHeader::check`]).
pub fn meta_from_bytes<T: Topic>(bytes: &[u8]) -> Option<T::Meta> {
    if bytes.len() != std::mem::size_of::<T::Meta>() {
        return None;
    }
    // SAFETY: the length is the meta block's size (checked above), and the meta blocks of
    // `shared_types` hold only integers, floats and arrays of them (enums travel as u32 and are
    // read through `TryFrom`), so any bytes are a valid value, the same trust a subscriber gives
    // shared memory another process wrote. `read_unaligned`: the buffer has no alignment.
    Some(unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<T::Meta>()) })
}

/// A hash of this host's boot id: two processes with the same value read the same
/// CLOCK_MONOTONIC. 0 when the kernel does not say (stamps are then rebased by the Unix clock).
pub fn local_boot_id() -> u64 {
    std::fs::read_to_string("/proc/sys/kernel/random/boot_id")
        .map(|s| fnv1a(s.trim().as_bytes()).max(1))
        .unwrap_or(0)
}

/// FNV-1a, 64 bit: a stable hash for ids (not for security).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::{Component, Point3f, PointCloud, PointCloudMeta, StereoFrame};

    fn header_of(elems: usize) -> WireHeader {
        WireHeader {
            link_seq: 7,
            sender_id: 0xdead_beef,
            boot_id: 42,
            sent_mono_ns: 1_000,
            sent_unix_ns: 2_000,
            ..WireHeader::new(&WireType::of::<PointCloud>(), elems)
        }
    }

    fn cloud_message(points: &[Point3f]) -> (PointCloudMeta, Vec<u8>) {
        let mut meta = PointCloudMeta {
            width: points.len() as u32,
            height: 1,
            ..Default::default()
        };
        meta.header = Header::new(5, 100);
        meta.header.set_stamp(Component::Acquisition, 100, 200);
        let bytes = encode::<PointCloud>(header_of(0), &meta, points);
        (meta, bytes)
    }

    #[test]
    fn a_message_round_trips() {
        let points = [
            Point3f {
                x: 1.0,
                y: 2.0,
                z: 3.0,
            },
            Point3f::INVALID,
        ];
        let (meta, bytes) = cloud_message(&points);
        assert_eq!(
            bytes.len(),
            HEADER_LEN + size_of::<PointCloudMeta>() + 2 * 12
        );
        let h = WireHeader::decode(&bytes).unwrap();
        assert_eq!(h, header_of(2));
        assert_eq!(h.type_name(), "PointCloud");
        h.check(&WireType::of::<PointCloud>(), 10, bytes.len())
            .unwrap();
        let m = HEADER_LEN + size_of::<PointCloudMeta>();
        let back = meta_from_bytes::<PointCloud>(&bytes[HEADER_LEN..m]).unwrap();
        assert_eq!(back.header, meta.header);
        assert_eq!(back.width, 2);
        assert_eq!(&bytes[m..m + 4], &1.0f32.to_le_bytes());
        assert!(meta_from_bytes::<PointCloud>(&bytes[HEADER_LEN..m - 1]).is_none());
    }

    #[test]
    fn truncated_and_foreign_bytes_are_refused() {
        let (_, bytes) = cloud_message(&[Point3f::INVALID]);
        assert_eq!(
            WireHeader::decode(&bytes[..50]),
            Err(WireError::Truncated { len: 50 })
        );
        assert_eq!(
            WireHeader::decode(&[]),
            Err(WireError::Truncated { len: 0 })
        );
        let e = WireHeader::decode(b"{\"json\": 1}").unwrap_err();
        assert!(matches!(e, WireError::Magic { .. }), "{e}");
        assert!(
            e.to_string().contains("not a regrasp bridge message"),
            "{e}"
        );
        // The header is whole but the message is cut: the length check names both counts.
        let h = WireHeader::decode(&bytes).unwrap();
        let e = h
            .check(&WireType::of::<PointCloud>(), 10, bytes.len() - 5)
            .unwrap_err();
        assert!(matches!(e, WireError::Length { .. }), "{e}");
        assert!(
            e.to_string()
                .contains(&format!("{} bytes", bytes.len() - 5)),
            "{e}"
        );
    }

    #[test]
    fn another_version_or_header_length_is_refused() {
        let (_, mut bytes) = cloud_message(&[]);
        bytes[4..6].copy_from_slice(&2u16.to_le_bytes());
        let e = WireHeader::decode(&bytes).unwrap_err();
        assert_eq!(e, WireError::Version { found: 2 });
        assert!(e.to_string().contains("version 2") && e.to_string().contains("version 1"));
        bytes[4..6].copy_from_slice(&VERSION.to_le_bytes());
        bytes[6..8].copy_from_slice(&64u16.to_le_bytes());
        assert_eq!(
            WireHeader::decode(&bytes),
            Err(WireError::HeaderLen { found: 64 })
        );
    }

    #[test]
    fn another_type_or_layout_is_refused_by_name() {
        let (_, bytes) = cloud_message(&[Point3f::INVALID]);
        let h = WireHeader::decode(&bytes).unwrap();
        let e = h
            .check(&WireType::of::<StereoFrame>(), 10, bytes.len())
            .unwrap_err();
        assert_eq!(
            e,
            WireError::Type {
                found: "PointCloud".into(),
                expected: "StereoFrame"
            }
        );
        // Same name, another meta layout (an older shared_types on the peer).
        let mut old = WireType::of::<PointCloud>();
        old.meta_size -= 32;
        let e = h.check(&old, 10, bytes.len()).unwrap_err();
        assert!(
            matches!(
                e,
                WireError::Size {
                    what: "meta block",
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("PointCloud"), "{e}");
        let mut old = WireType::of::<PointCloud>();
        old.elem_size = 16;
        let e = h.check(&old, 10, bytes.len()).unwrap_err();
        assert!(matches!(
            e,
            WireError::Size {
                what: "element",
                found: 12,
                expected: 16,
                ..
            }
        ));
        // More elements than the local service admits.
        let e = h
            .check(&WireType::of::<PointCloud>(), 0, bytes.len())
            .unwrap_err();
        assert_eq!(e, WireError::TooMany { count: 1, max: 0 });
    }

    #[test]
    fn a_huge_announced_count_does_not_overflow() {
        let mut h = header_of(0);
        h.elem_count = u64::MAX / 2;
        assert!(matches!(
            h.check(&WireType::of::<PointCloud>(), usize::MAX, 100),
            Err(WireError::Length { .. })
        ));
    }

    #[test]
    fn clocks_of_one_boot_pass_through_and_others_are_rebased() {
        let h = WireHeader {
            boot_id: 9,
            sent_mono_ns: 5_000,
            sent_unix_ns: 1_000_000,
            ..header_of(0)
        };
        assert_eq!(h.clock_offset_ns(9, 123, 456), 0);
        // The other host's monotonic clock is 1 s ahead of ours relative to Unix time, and the
        // link took 300 ns: their 5_000 is our 5_000 - 1 s ... plus nothing of the link, which
        // stays in the stamps.
        let now_unix = 1_000_300;
        let now_mono = 5_300 + 1_000_000_000;
        let off = h.clock_offset_ns(8, now_mono, now_unix);
        assert_eq!(off, 1_000_000_000);
        let mut hd = Header::new(1, 4_000);
        hd.set_stamp(Component::Acquisition, 4_000, 4_500);
        hd.add_link(4_600, 4_700);
        rebase(&mut hd, off);
        assert_eq!(hd.capture_ns, 1_000_004_000);
        assert_eq!(hd.stamp(Component::Acquisition).end_ns, 1_000_004_500);
        assert_eq!(hd.links[0].start_ns, 1_000_004_600);
        assert!(
            !hd.stamp(Component::Denoising).is_set(),
            "unset stays unset"
        );
        assert!(!hd.links[1].is_set());
        // Unknown boot ids never count as the same host.
        let h0 = WireHeader { boot_id: 0, ..h };
        assert_ne!(h0.clock_offset_ns(0, now_mono, now_unix), 0);
    }

    #[test]
    fn the_boot_id_is_stable() {
        assert_eq!(local_boot_id(), local_boot_id());
        assert_ne!(fnv1a(b"a"), fnv1a(b"b"));
    }
}
