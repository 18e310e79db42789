//! The command line every stage process accepts; the launcher passes exactly these.

use std::path::PathBuf;

#[derive(Debug, Clone, clap::Args)]
/// The arguments the launcher passes every stage process.
pub struct ProcessArgs {
    /// Pipeline config file (the launcher passes its own).
    #[arg(long, default_value = "config/pipeline.toml", env = "REGRASP_CONFIG")]
    pub config: PathBuf,
    /// This process's `[[process]]` name in the config.
    #[arg(long)]
    pub name: String,
    /// Service-name prefix, overriding `pipeline.prefix` (tests use a unique one).
    #[arg(long, env = "REGRASP_PREFIX")]
    pub prefix: Option<String>,
}
