//! `regrasp camera check`: open the configured device(s), capture for a while, and say how the
//! camera behaves: rate, frames the driver dropped, frames that did not decode, timestamp
//! jitter, and (two devices) how far apart the eyes' timestamps are. Needs no calibration, so
//! it is the first thing to run on a new rig.

use crate::config::PixelFormat;
use crate::decode::Decoder;
use crate::source::{Opener, Poll, RawFrame, SourceError};
use serde::Serialize;
use shared_types::ImageEncoding;
use shared_types::clock::monotonic_ns;
use std::time::Duration;

/// What one device did during the check.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct DeviceCheck {
    /// The device.
    pub device: String,
    /// Frames received.
    pub frames: u64,
    /// Frames per second over the check (from the buffer timestamps).
    pub fps: f64,
    /// Frames the driver skipped (gaps in its sequence numbers).
    pub driver_dropped: u64,
    /// Buffers the driver flagged as corrupt.
    pub flagged_corrupt: u64,
    /// Frames that did not decode (truncated or broken MJPEG, short YUYV).
    pub decode_failures: u64,
    /// The first decode failure, if any.
    pub first_decode_error: Option<String>,
    /// Frame interval p50 / p99 / max (ms), from the buffer timestamps.
    pub interval_ms: [f64; 3],
    /// p99 deviation of the intervals from their median (ms): the timestamp jitter.
    pub jitter_p99_ms: f64,
    /// Dequeue time minus buffer timestamp, p50 / p99 (ms): how late frames reach us.
    pub delivery_ms: [f64; 2],
    /// Stream errors during the check.
    pub errors: Vec<String>,
}

/// The whole check.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct CheckReport {
    /// Seconds captured.
    pub seconds: f64,
    /// Per device, left first.
    pub devices: Vec<DeviceCheck>,
    /// Two devices: |left − right| timestamp of the nearest partner, p50 / p99 / max (ms).
    pub pair_offset_ms: Option<[f64; 3]>,
}

struct Seen {
    timestamps: Vec<u64>,
    check: DeviceCheck,
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn sorted(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v
}

fn capture_one(
    mut opener: Box<dyn Opener>,
    format: PixelFormat,
    width: u32,
    height: u32,
    duration: Duration,
) -> Result<Seen, SourceError> {
    let mut source = opener.open()?;
    let mut decoder = Decoder::new(format, width, height, ImageEncoding::Rgb8);
    let mut out = vec![0u8; width as usize * height as usize * 3];
    let mut check = DeviceCheck {
        device: opener.describe(),
        ..DeviceCheck::default()
    };
    let mut frame = RawFrame::default();
    let mut timestamps = Vec::new();
    let mut delivery = Vec::new();
    let mut last_seq: Option<u32> = None;
    let end = monotonic_ns() + duration.as_nanos() as u64;
    while monotonic_ns() < end {
        match source.next_frame(&mut frame, Duration::from_millis(200)) {
            Ok(Poll::Frame) => {
                let now = monotonic_ns();
                check.frames += 1;
                if let Some(p) = last_seq {
                    let gap = frame.sequence.wrapping_sub(p).saturating_sub(1);
                    if gap < 1 << 20 {
                        check.driver_dropped += u64::from(gap);
                    }
                }
                last_seq = Some(frame.sequence);
                if frame.corrupt {
                    check.flagged_corrupt += 1;
                    continue;
                }
                if let Err(e) = decoder.decode(&frame.data, &mut out) {
                    check.decode_failures += 1;
                    check
                        .first_decode_error
                        .get_or_insert_with(|| e.to_string());
                }
                timestamps.push(frame.timestamp_ns);
                delivery.push(now.saturating_sub(frame.timestamp_ns) as f64 / 1e6);
            }
            Ok(Poll::Timeout) => {}
            Err(e) => {
                check.errors.push(e.to_string());
                if check.errors.len() > 3 {
                    break;
                }
                std::thread::sleep(Duration::from_millis(200));
                match opener.open() {
                    Ok(s) => source = s,
                    Err(e) => check.errors.push(format!("re-open: {e}")),
                }
            }
        }
    }
    let intervals = sorted(
        timestamps
            .windows(2)
            .map(|w| w[1].saturating_sub(w[0]) as f64 / 1e6)
            .collect(),
    );
    let median = quantile(&intervals, 0.5);
    check.interval_ms = [
        median,
        quantile(&intervals, 0.99),
        intervals.last().copied().unwrap_or(0.0),
    ];
    check.jitter_p99_ms = quantile(
        &sorted(intervals.iter().map(|i| (i - median).abs()).collect()),
        0.99,
    );
    if let (Some(a), Some(b)) = (timestamps.first(), timestamps.last())
        && b > a
    {
        check.fps = (timestamps.len() - 1) as f64 / ((b - a) as f64 / 1e9);
    }
    let delivery = sorted(delivery);
    check.delivery_ms = [quantile(&delivery, 0.5), quantile(&delivery, 0.99)];
    Ok(Seen { timestamps, check })
}

/// Captures from every opener (each in its own thread) for `duration` and reports. Frames are
/// decoded (not rectified) to find broken ones. An opener that fails to open is an error.
pub fn check(
    openers: Vec<Box<dyn Opener>>,
    format: PixelFormat,
    width: u32,
    height: u32,
    duration: Duration,
) -> Result<CheckReport, SourceError> {
    let handles: Vec<_> = openers
        .into_iter()
        .map(|o| std::thread::spawn(move || capture_one(o, format, width, height, duration)))
        .collect();
    let mut seen = Vec::new();
    for h in handles {
        match h.join() {
            Ok(r) => seen.push(r?),
            Err(_) => {
                return Err(SourceError::Io {
                    device: "camera check".into(),
                    op: "capture thread",
                    source: std::io::Error::other("the capture thread panicked"),
                });
            }
        }
    }
    let pair_offset_ms = (seen.len() == 2).then(|| {
        let (l, r) = (&seen[0].timestamps, &seen[1].timestamps);
        let offsets = sorted(
            l.iter()
                .filter_map(|&t| {
                    let i = r.partition_point(|&x| x < t);
                    [i.checked_sub(1), Some(i)]
                        .into_iter()
                        .flatten()
                        .filter_map(|j| r.get(j))
                        .map(|&x| x.abs_diff(t) as f64 / 1e6)
                        .min_by(f64::total_cmp)
                })
                .collect(),
        );
        [
            quantile(&offsets, 0.5),
            quantile(&offsets, 0.99),
            offsets.last().copied().unwrap_or(0.0),
        ]
    });
    Ok(CheckReport {
        seconds: duration.as_secs_f64(),
        devices: seen.into_iter().map(|s| s.check).collect(),
        pair_offset_ms,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::source::{MemoryOpener, MemorySource, Scripted};

    fn at(t_ms: u64, seq: u32, data: Vec<u8>) -> Scripted {
        Scripted::Frame(RawFrame {
            data,
            timestamp_ns: 1_000_000_000 + t_ms * 1_000_000,
            sequence: seq,
            corrupt: false,
        })
    }

    #[test]
    fn rate_drops_jitter_and_broken_frames() {
        let good = vec![128u8; 8 * 2 * 2];
        // 10 ms frames, one late (13 ms), sequence 4 skipped by the driver, one short frame.
        let script = vec![
            at(0, 0, good.clone()),
            at(10, 1, good.clone()),
            at(23, 2, good.clone()),
            at(30, 3, good.clone()),
            at(50, 5, good.clone()),
            at(60, 6, vec![1, 2, 3]),
        ];
        let src = MemorySource::new("cam", script);
        let r = check(
            vec![Box::new(MemoryOpener::new("cam", [Some(src)]))],
            PixelFormat::Yuyv,
            8,
            2,
            Duration::from_millis(150),
        )
        .unwrap();
        let d = &r.devices[0];
        assert_eq!((d.frames, d.driver_dropped, d.decode_failures), (6, 1, 1));
        assert!(d.first_decode_error.as_deref().unwrap().contains("YUYV"));
        assert_eq!(d.interval_ms[0], 10.0);
        assert_eq!(d.interval_ms[2], 20.0);
        assert!(d.jitter_p99_ms >= 3.0);
        assert!(r.pair_offset_ms.is_none());
    }

    #[test]
    fn two_devices_report_their_offsets() {
        let f = vec![128u8; 8 * 2 * 2];
        let left = MemorySource::new("l", (0..5).map(|i| at(i * 10, i as u32, f.clone())));
        let right = MemorySource::new("r", (0..5).map(|i| at(i * 10 + 2, i as u32, f.clone())));
        let r = check(
            vec![
                Box::new(MemoryOpener::new("l", [Some(left)])),
                Box::new(MemoryOpener::new("r", [Some(right)])),
            ],
            PixelFormat::Yuyv,
            8,
            2,
            Duration::from_millis(100),
        )
        .unwrap();
        assert_eq!(r.pair_offset_ms, Some([2.0, 2.0, 2.0]));
    }
}
