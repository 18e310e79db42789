//! A join stage for the cross-process tests: pairs two StereoFrame streams (ports `a`, `b`) by
//! sequence number and republishes the first one's content (port `joined`) with both streams'
//! stamps. Never part of the product.

use runtime::{Fault, Join, Msg, Out, Port, Stage, StageFault, StepContext, Writer};
use shared_types::StereoFrame;
use shared_types::topic::Meta as _;

#[derive(Debug, thiserror::Error)]
#[error("joined frames differ")]
struct Differ;

impl StageFault for Differ {
    fn fault(&self) -> Fault {
        Fault::Input
    }
}

struct JoinTest;

impl Stage for JoinTest {
    type Input = Join<StereoFrame, StereoFrame>;
    type Output = Out<StereoFrame>;
    type Error = Differ;
    const INPUTS: &'static [Port] = &[Port::new("a"), Port::new("b")];
    const OUTPUTS: &'static [Port] = &[Port::new("joined")];

    fn process(
        &mut self,
        _ctx: &StepContext,
        (a, b): (Msg<'_, StereoFrame>, Msg<'_, StereoFrame>),
        out: &mut Writer<'_, StereoFrame>,
    ) -> Result<(), Differ> {
        if a.meta.header().seq != b.meta.header().seq || a.data != b.data {
            return Err(Differ);
        }
        out.publish(a.data.len(), |m| {
            *m.meta = shared_types::StereoFrameMeta {
                header: m.meta.header,
                ..*a.meta
            };
            m.data.copy_from_slice(a.data);
        });
        Ok(())
    }
}

fn main() -> std::process::ExitCode {
    runtime::stage_main("regrasp-test-join", "joins two frame streams", |_| {
        Ok::<_, runtime::BoxError>(JoinTest)
    })
}
