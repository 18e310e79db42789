use super::common::PipelineArgs;
use anyhow::Result;
use bridge::record::{RecordOptions, record};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output MCAP file.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Services to record, comma-separated (default: every service in the config).
    #[arg(long, value_delimiter = ',')]
    pub topics: Vec<String>,
    /// Stop after S seconds (default: at Ctrl-C).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Chunk compression: none, lz4 or zstd.
    #[arg(long, default_value = "lz4")]
    pub compression: recording::mcap_write::Compression,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
}

pub fn run(a: Args) -> Result<ExitCode> {
    let p = a.pipeline.open("regrasp-record")?;
    let opts = RecordOptions {
        output: a.output.clone(),
        topics: a.topics,
        duration_s: a.duration,
        compression: a.compression,
    };
    let r = record(&p.node, &p.config, &p.names, &opts, || {
        Ok(runtime::readiness::notify_ready()?)
    })?;
    eprintln!(
        "record: {} message(s) in {:.1} s to {}",
        r.messages,
        r.elapsed_s,
        a.output.display()
    );
    for (s, n, g) in r.per_service {
        match g.first {
            None => eprintln!("  {s:<20} {n}"),
            Some((after, next)) => eprintln!(
                "  {s:<20} {n}  ({} missed in {} gap(s), the first after {after} before {next}; see /{s}/gap in the file)",
                g.missing, g.gaps
            ),
        }
    }
    Ok(ExitCode::SUCCESS)
}
