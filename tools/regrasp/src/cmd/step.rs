use super::common::PipelineArgs;
use anyhow::Result;
use iceoryx2::prelude::*;
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Frames to step.
    #[arg(long, default_value_t = 1)]
    pub count: u32,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
}

pub fn run(a: Args) -> Result<ExitCode> {
    anyhow::ensure!(a.count > 0, "--count must be at least 1");
    let p = a.pipeline.open("regrasp-step")?;
    let name = p.names.replay_step();
    let svc = p
        .node
        .service_builder(&ServiceName::new(&name).map_err(|e| anyhow::anyhow!("{e:?}"))?)
        .event()
        .open()
        .map_err(|e| {
            anyhow::anyhow!(
                "no paused replay on `{name}` ({e:?}); start one with `regrasp replay --paused`"
            )
        })?;
    // The service exists a moment before the replay's listener does: wait for the listener.
    let end = std::time::Instant::now() + std::time::Duration::from_secs(5);
    while svc.dynamic_config().number_of_listeners() == 0 {
        anyhow::ensure!(
            std::time::Instant::now() < end,
            "no paused replay listens on `{name}`"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let notifier = svc
        .notifier_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    for _ in 0..a.count {
        notifier.notify().map_err(|e| anyhow::anyhow!("{e:?}"))?;
        // One event per frame: let the replay take each before the next.
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    Ok(ExitCode::SUCCESS)
}
