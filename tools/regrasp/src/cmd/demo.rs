use super::common::PipelineArgs;
use anyhow::{Context as _, Result};
use bridge::replay::{ReplayOptions, replay};
use monitor::MonitorOptions;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Recording to play (default: generated scenes of the four paper objects, rendered on
    /// first use with `regrasp synth`).
    #[arg(long)]
    pub recording: Option<PathBuf>,
    /// Where the generated recording lives.
    #[arg(long, default_value = "target/regrasp/demo_scenes.mcap")]
    pub sample: PathBuf,
    /// Times to play the recording.
    #[arg(long, default_value_t = 3)]
    pub loops: u32,
    /// Replay speed factor.
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// Print the final report as JSON.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
}

pub fn run(a: Args) -> Result<ExitCode> {
    anyhow::ensure!(a.loops > 0, "--loops must be at least 1");
    anyhow::ensure!(a.rate > 0.0, "--rate must be > 0 for the demo");
    let source = match a.recording.clone() {
        Some(r) => r,
        None => {
            if !a.sample.is_file() {
                write_scenes(&a.sample)?;
            }
            a.sample.clone()
        }
    };
    // A prefix of our own, so the demo never disturbs a running pipeline.
    let mut pipeline_args = a.pipeline.clone();
    let prefix = pipeline_args
        .prefix
        .clone()
        .unwrap_or_else(|| format!("demo_{}", std::process::id()));
    pipeline_args.prefix = Some(prefix.clone());
    let p = pipeline_args.open("regrasp-demo")?;

    // The stages of the config, if it has any, run under a launcher child.
    let mut launcher_child = None;
    if !p.config.processes.is_empty() {
        let exe = std::env::current_exe().context("locating the regrasp binary")?;
        let args = vec![
            "launch".to_string(),
            p.config.file.display().to_string(),
            "--prefix".into(),
            prefix.clone(),
        ];
        // The launcher's status lines go to stderr: stdout carries the report (`--json`).
        use std::os::fd::AsFd;
        let stderr = std::io::stderr().as_fd().try_clone_to_owned()?;
        let mut child = launcher::child::spawn_with_stdout(&exe, &args, true, stderr.into())?;
        loop {
            match child.read_ready() {
                launcher::child::ReadyState::Ready => break,
                launcher::child::ReadyState::Closed => {
                    anyhow::bail!("the pipeline did not start (see above)")
                }
                launcher::child::ReadyState::Pending => {}
            }
        }
        launcher_child = Some(child);
    } else {
        eprintln!(
            "{} lists no stage processes yet: replaying into the monitor only",
            p.config.file.display()
        );
    }

    let service = super::common::pick_service(
        &p,
        &pipeline_args,
        None,
        shared_types::TopicKind::StereoFrame,
        true,
    )?;
    let frames_per_loop = {
        let mut src = recording::FrameSource::open(&source, 10.0)?;
        let mut pair = recording::StereoPair::default();
        let mut n = 0u64;
        let mut last = 0;
        while src.next_into(&mut pair)? {
            n += 1;
            last = pair.time_ns;
        }
        (n, last as f64 / 1e9)
    };
    let play_s = frames_per_loop.1 * a.loops as f64 / a.rate;
    let opts = ReplayOptions {
        source: source.clone(),
        rate: a.rate,
        looped: a.loops > 1,
        start_offset_s: 0.0,
        paused: false,
        folder_fps: 10.0,
        wait_subscribers: Some(1),
        max_frames: Some(frames_per_loop.0 * a.loops as u64),
        progress: false,
        mounted_pose: super::common::mounted_pose(&a.pipeline.config, None)?,
    };
    let (cfg, names) = (p.config.clone(), p.names.clone());
    let service_for_replay = service.clone();
    let replayer = std::thread::spawn(move || -> Result<bridge::replay::ReplayReport> {
        let node = iceoryx2::prelude::NodeBuilder::new()
            .create::<runtime::Ipc>()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        replay(&node, &cfg, &names, &service_for_replay, &opts, || Ok(()))
    });
    eprintln!(
        "demo: playing {} {}x on `{}` ({:.1} s)",
        source.display(),
        a.loops,
        p.names.data(&service),
        play_s
    );
    use std::io::IsTerminal;
    let mopts = MonitorOptions {
        services: vec![],
        window_s: play_s.max(1.0) + 2.0,
        refresh_s: 1.0,
        duration_s: Some(play_s + 1.5),
        redraw: std::io::stdout().is_terminal() && !a.json,
        quiet: a.json,
    };
    let report = monitor::monitor(&p.node, &p.config, &p.names, &mopts);
    let replayed = replayer
        .join()
        .map_err(|_| anyhow::anyhow!("the replay thread panicked"))?;
    if let Some(child) = launcher_child {
        child.signal(launcher::child::Signal::SIGTERM);
        launcher::child::wait(child.pid);
    }
    let report = report?;
    let replayed = replayed?;
    if a.json {
        super::common::print_json(&report)?;
    } else {
        println!(
            "--- demo: {} frame(s) replayed in {:.1} s\n{}",
            replayed.frames,
            replayed.elapsed_s,
            report.render()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// The demo's recording: 20 generated scenes of the objects in config/objects, 5 frames/s.
fn write_scenes(path: &std::path::Path) -> Result<()> {
    use clap::Parser as _;
    #[derive(clap::Parser)]
    struct Synth {
        #[command(flatten)]
        args: synth::cli::SynthArgs,
    }
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let tmp = path.with_extension("mcap.tmp");
    let tmp_arg = tmp.display().to_string();
    let argv = [
        "synth", "--scenes", "20", "--seed", "1", "--fps", "5", "-o", &tmp_arg,
    ];
    let synth = Synth::try_parse_from(argv).context("demo scene options")?;
    synth::cli::run_synth(&synth.args)?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
