//! A stage that copies its StereoFrame input to its StereoFrame output, byte for byte. It lets
//! the cross-process tests drive the runtime, the launcher and replay before real stages exist.
//! Settings: `crash_after = N` exits with an error after N frames (restart tests).

use clap::Parser;
use runtime::{Msg, MsgMut, ProcessArgs, Stage, StageError};
use shared_types::StereoFrame;
use shared_types::topic::Meta as _;

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    process: ProcessArgs,
}

#[derive(Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Settings {
    crash_after: Option<u64>,
}

struct Passthrough {
    settings: Settings,
    frames: u64,
}

impl Stage for Passthrough {
    type In = StereoFrame;
    type Out = StereoFrame;
    fn output_len(&self, input: &Msg<'_, StereoFrame>) -> Result<usize, StageError> {
        Ok(input.data.len())
    }
    fn process(
        &mut self,
        input: &Msg<'_, StereoFrame>,
        out: &mut MsgMut<'_, StereoFrame>,
    ) -> Result<(), StageError> {
        let header = *out.meta.header();
        *out.meta = *input.meta;
        *out.meta.header_mut() = header;
        out.data.copy_from_slice(input.data);
        self.frames += 1;
        if self.settings.crash_after.is_some_and(|n| self.frames >= n) {
            return Err(StageError::Fatal(anyhow::anyhow!("crash_after reached")));
        }
        Ok(())
    }
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    runtime::logging::init("warn");
    let ctx = runtime::Context::new(&cli.process)?;
    let settings: Settings = ctx.settings()?;
    runtime::run_stage(
        &ctx,
        Passthrough {
            settings,
            frames: 0,
        },
    )?;
    Ok(())
}
