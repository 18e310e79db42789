//! The V4L2 layer against real devices: a missing one is named; a present one streams a frame
//! in one of the formats we decode (skipped, with a message, where there is none, as on CI).

use camera::config::PixelFormat;
use camera::source::{Opener, Poll, RawFrame};
use camera::v4l2::{self, DeviceRequest, V4l2Opener};
use std::time::Duration;

#[test]
fn a_missing_device_is_named() {
    let mut o = V4l2Opener {
        request: DeviceRequest {
            device: "/dev/regrasp-no-such-video".into(),
            format: PixelFormat::Yuyv,
            width: 640,
            height: 480,
            fps: 30.0,
            buffers: 4,
        },
    };
    let e = o.open().err().expect("no such device").to_string();
    assert!(e.contains("/dev/regrasp-no-such-video"), "{e}");
}

#[test]
fn a_present_device_streams_a_frame() {
    if !v4l2::SUPPORTED {
        eprintln!("built without the v4l2 feature; skipped");
        return;
    }
    let ours = |fourcc: &str| -> Option<PixelFormat> {
        PixelFormat::from_fourcc(fourcc.as_bytes().try_into().ok()?)
    };
    let found = v4l2::device_nodes().into_iter().find_map(|n| {
        let d = v4l2::describe_device(&n).ok()?;
        let f = d.formats.iter().find(|f| ours(&f.fourcc).is_some())?;
        let (size, rates) = f.sizes.first()?;
        let (w, h) = size.split_once('x')?;
        Some((
            n,
            ours(&f.fourcc)?,
            w.parse::<u32>().ok()?,
            h.parse::<u32>().ok()?,
            rates.first().copied().unwrap_or(30.0),
        ))
    });
    let Some((device, format, width, height, fps)) = found else {
        eprintln!("no V4L2 capture device offering YUYV or MJPG here; skipped");
        return;
    };
    let mut o = V4l2Opener {
        request: DeviceRequest {
            device: device.clone(),
            format,
            width,
            height,
            fps,
            buffers: 4,
        },
    };
    let mut src = o.open().unwrap();
    let mut frame = RawFrame::default();
    let mut got = false;
    for _ in 0..50 {
        if src
            .next_frame(&mut frame, Duration::from_millis(200))
            .unwrap()
            == Poll::Frame
        {
            got = true;
            break;
        }
    }
    assert!(got, "{} delivered no frame in 10 s", device.display());
    assert!(!frame.data.is_empty() && frame.timestamp_ns > 0);
}
