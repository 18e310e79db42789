//! `regrasp-arm estop | reset | hold`: sends one request to a running arm process, as an
//! ArmCommand of that kind on the service its `commands` port maps to, and waits until the
//! process acknowledged it (exits non-zero when none did within 2 s).
//!
//! ```text
//! regrasp-arm estop [--config config/pipeline.toml] [--prefix P] [--name arm]
//! ```

use iceoryx2::prelude::*;
use runtime::{BoxError, PipelineConfig, Sender};
use shared_types::{ArmCommand, ArmCommandMeta, CommandKind, Header, ServiceNames};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Sends `kind` with the arguments after the verb.
pub fn main(kind: CommandKind, args: &[String]) -> Result<(), BoxError> {
    let mut config = PathBuf::from(
        std::env::var("REGRASP_CONFIG").unwrap_or_else(|_| "config/pipeline.toml".into()),
    );
    let mut prefix = std::env::var("REGRASP_PREFIX").ok();
    let mut name = "arm".to_string();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = || it.next().cloned().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--config" => config = PathBuf::from(value()?),
            "--prefix" => prefix = Some(value()?),
            "--name" => name = value()?,
            other => return Err(format!("unknown argument `{other}`").into()),
        }
    }
    let cfg = PipelineConfig::load(&config)?;
    let process = cfg.process(&name)?;
    let service = process
        .inputs
        .get("commands")
        .ok_or_else(|| {
            format!(
                "process `{name}` has no `commands` input in {}",
                config.display()
            )
        })?
        .clone();
    let prefix = prefix.unwrap_or_else(|| cfg.pipeline.prefix.clone());
    let names = ServiceNames::new(&prefix)?;
    let node = NodeBuilder::new()
        .create::<runtime::Ipc>()
        .map_err(|e| format!("iceoryx2 node: {e:?}"))?;
    let tx = Sender::<ArmCommand>::open(&node, &cfg, &names, &service)?;
    let seq = shared_types::clock::monotonic_ns();
    tx.publish(0, |meta, _| -> Result<(), std::convert::Infallible> {
        *meta = ArmCommandMeta {
            header: Header::new(seq, seq),
            kind: kind.into(),
            ..Default::default()
        };
        Ok(())
    })?
    .map_err(|e| match e {})?;
    // stay until the arm process took it (its acknowledgement), or give up
    let want = runtime::ports::ack_id(seq);
    let deadline = Instant::now() + Duration::from_secs(2);
    let mut taken = false;
    while !taken && Instant::now() < deadline {
        tx.consumed_listener()
            .timed_wait(
                |e| taken |= e.id.as_value() == want,
                Duration::from_millis(50),
            )
            .map_err(|e| format!("waiting for the acknowledgement: {e:?}"))?;
    }
    if !taken {
        return Err(format!(
            "no arm process on `{prefix}/{service}` took the {kind:?} request within 2 s"
        )
        .into());
    }
    println!("{kind:?} taken on `{prefix}/{service}`");
    Ok(())
}
