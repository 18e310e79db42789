//! A complete regrasp stage: stereo pairs in, the same pairs in grey out.
//!
//! Run it inside a pipeline by adding to `pipeline.toml`
//!
//! ```toml
//! [services.stereo_mono]
//! type = "StereoFrame"
//!
//! [[process]]
//! name = "mono"
//! command = "target/debug/examples/mono"
//! inputs = { frame = "stereo_frame" }
//! outputs = { mono = "stereo_mono" }
//! ```
//!
//! The stage is a plain struct; `process` gets the input in shared memory and a writer that
//! loans the output once the stage knows its length. The runtime does the rest: ports, WaitSet,
//! stamps, readiness, shutdown. Its unit test runs it on in-memory messages.

use runtime::{Fault, In, Msg, Out, Port, Stage, StageFault, StepContext, Writer};
use shared_types::{ImageEncoding, StereoFrame, StereoFrameMeta};

/// What can be wrong with an input: the runtime logs it, skips the frame and goes on.
#[derive(Debug, thiserror::Error)]
enum MonoError {
    #[error("frame carries {got} bytes, its meta block says {expected}")]
    Size { got: usize, expected: usize },
    #[error("encoding {0} is not rgb8 or mono8")]
    Encoding(u32),
}

impl StageFault for MonoError {
    fn fault(&self) -> Fault {
        Fault::Input
    }
}

struct Mono;

impl Stage for Mono {
    type Input = In<StereoFrame>;
    type Output = Out<StereoFrame>;
    type Error = MonoError;
    const INPUTS: &'static [Port] = &[Port::new("frame")];
    const OUTPUTS: &'static [Port] = &[Port::new("mono")];

    fn process(
        &mut self,
        _ctx: &StepContext,
        frame: Msg<'_, StereoFrame>,
        out: &mut Writer<'_, StereoFrame>,
    ) -> Result<(), MonoError> {
        let meta = frame.meta;
        let encoding = meta.encoding().map_err(|e| MonoError::Encoding(e.value))?;
        if frame.data.len() != meta.payload_len() {
            return Err(MonoError::Size {
                got: frame.data.len(),
                expected: meta.payload_len(),
            });
        }
        let pixels = frame.data.len() / encoding.channels();
        out.publish(pixels, |msg| {
            // Keep the header the runtime pre-filled (sequence number, stamps so far).
            *msg.meta = StereoFrameMeta {
                header: msg.meta.header,
                encoding: ImageEncoding::Mono8.into(),
                ..*meta
            };
            match encoding {
                ImageEncoding::Mono8 => msg.data.copy_from_slice(frame.data),
                ImageEncoding::Rgb8 => {
                    for (grey, rgb) in msg.data.iter_mut().zip(frame.data.chunks_exact(3)) {
                        // ITU-R BT.601 luma, in integers
                        let y = 299 * rgb[0] as u32 + 587 * rgb[1] as u32 + 114 * rgb[2] as u32;
                        *grey = ((y + 500) / 1000) as u8;
                    }
                }
            }
        });
        Ok(())
    }
}

fn main() -> std::process::ExitCode {
    runtime::stage_main("mono", "stereo pairs in grey", |_ctx| {
        Ok::<_, runtime::BoxError>(Mono)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use runtime::OwnedMsg;
    use runtime::harness::Harness;

    fn frame(encoding: ImageEncoding, data: Vec<u8>) -> OwnedMsg<StereoFrame> {
        let meta = StereoFrameMeta {
            header: shared_types::Header::new(7, 100),
            width: 2,
            height: 1,
            encoding: encoding.into(),
            ..Default::default()
        };
        OwnedMsg::new(meta, data)
    }

    #[test]
    fn rgb_becomes_grey_and_keeps_its_header() {
        let mut h = Harness::new(Mono);
        let input = frame(
            ImageEncoding::Rgb8,
            vec![255, 255, 255, 0, 0, 0, 255, 0, 0, 0, 0, 255],
        );
        let out = h.step(&input).unwrap();
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].data, vec![255, 0, 76, 29]);
        assert_eq!(out[0].meta.encoding(), Ok(ImageEncoding::Mono8));
        assert_eq!(out[0].meta.header.seq, 7);
    }

    #[test]
    fn a_short_frame_is_rejected() {
        let mut h = Harness::new(Mono);
        let err = h.step(&frame(ImageEncoding::Rgb8, vec![0; 5])).unwrap_err();
        assert!(matches!(
            err,
            MonoError::Size {
                got: 5,
                expected: 12
            }
        ));
        assert_eq!(h.stats().rejected, 1);
    }
}
