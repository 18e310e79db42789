//! What the long offline runs (`regrasp train`, `regrasp eval optimizer`) share: the robot
//! model of `--robot`, a worker pool, progress bars.

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use robot::RobotModel;

/// The robot of `--robot`, or the default.
pub fn load_robot(path: Option<&std::path::Path>) -> anyhow::Result<RobotModel> {
    match path {
        Some(p) => RobotModel::from_toml_file(p)
            .with_context(|| format!("loading the robot model {}", p.display())),
        None => Ok(RobotModel::default_herb()),
    }
}

/// A rayon pool of `threads` workers (0: rayon's default).
pub fn thread_pool(threads: usize) -> anyhow::Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("starting the worker threads")
}

/// A progress bar over `len` units.
pub fn progress_bar(len: u64, what: &str) -> ProgressBar {
    progress_bar_template(
        len,
        &format!("{what} {{bar:40}} {{percent:>3}}% {{elapsed_precise}} (eta {{eta}})"),
    )
}

/// A bar like [`progress_bar`] that also shows its message (a phase, a problem number).
pub fn progress_bar_with_message(len: u64, what: &str) -> ProgressBar {
    progress_bar_template(
        len,
        &format!("{what} {{msg}} {{bar:40}} {{percent:>3}}% {{elapsed_precise}} (eta {{eta}})"),
    )
}

fn progress_bar_template(len: u64, template: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    let style =
        ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    bar
}
