//! A join stage for the cross-process tests: pairs two StereoFrame streams by sequence number
//! and republishes the first one's content with both streams' stamps. Never part of the product.

use clap::Parser;
use runtime::{JoinStage, Msg, MsgMut, ProcessArgs, StageError};
use shared_types::StereoFrame;
use shared_types::topic::Meta as _;

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    process: ProcessArgs,
}

struct Join;

impl JoinStage for Join {
    type A = StereoFrame;
    type B = StereoFrame;
    type Out = StereoFrame;
    fn output_len(
        &self,
        a: &Msg<'_, StereoFrame>,
        _b: &Msg<'_, StereoFrame>,
    ) -> Result<usize, StageError> {
        Ok(a.data.len())
    }
    fn process(
        &mut self,
        a: &Msg<'_, StereoFrame>,
        b: &Msg<'_, StereoFrame>,
        out: &mut MsgMut<'_, StereoFrame>,
    ) -> Result<(), StageError> {
        if a.meta.header().seq != b.meta.header().seq || a.data != b.data {
            return Err(StageError::Rejected("joined frames differ".into()));
        }
        let header = *out.meta.header();
        *out.meta = *a.meta;
        *out.meta.header_mut() = header;
        out.data.copy_from_slice(a.data);
        Ok(())
    }
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    runtime::logging::init("warn");
    let ctx = runtime::Context::new(&cli.process)?;
    runtime::run_join_stage(&ctx, Join)?;
    Ok(())
}
