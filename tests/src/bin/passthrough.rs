//! A stage that copies its StereoFrame input to its StereoFrame output, byte for byte. It lets
//! the cross-process tests drive the runtime, the launcher and replay before real stages exist.
//! Ports: `frame` in, `frame` out. Settings: `crash_after = N` fails the stage after N frames
//! (restart tests).

use runtime::{Fault, In, Msg, Out, Port, Stage, StageFault, StepContext, Writer};
use shared_types::StereoFrame;

#[derive(Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Settings {
    crash_after: Option<u64>,
}

#[derive(Debug, thiserror::Error)]
#[error("crash_after reached")]
struct Crash;

impl StageFault for Crash {
    fn fault(&self) -> Fault {
        Fault::Stage
    }
}

struct Passthrough {
    settings: Settings,
    frames: u64,
}

impl Stage for Passthrough {
    type Input = In<StereoFrame>;
    type Output = Out<StereoFrame>;
    type Error = Crash;
    const INPUTS: &'static [Port] = &[Port::new("frame")];
    const OUTPUTS: &'static [Port] = &[Port::new("frame")];

    fn process(
        &mut self,
        _ctx: &StepContext,
        input: Msg<'_, StereoFrame>,
        out: &mut Writer<'_, StereoFrame>,
    ) -> Result<(), Crash> {
        out.publish(input.data.len(), |m| {
            *m.meta = shared_types::StereoFrameMeta {
                header: m.meta.header,
                ..*input.meta
            };
            m.data.copy_from_slice(input.data);
        });
        self.frames += 1;
        if self.settings.crash_after.is_some_and(|n| self.frames >= n) {
            return Err(Crash);
        }
        Ok(())
    }
}

fn main() -> std::process::ExitCode {
    runtime::stage_main("regrasp-passthrough", "copies frames", |ctx| {
        Ok::<_, runtime::BoxError>(Passthrough {
            settings: ctx.settings()?,
            frames: 0,
        })
    })
}
