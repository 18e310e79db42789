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
    /// Where the figures go: the paper's Fig. 2 for the first scene of each object, and the
    /// latency distribution.
    #[arg(long, default_value = "target/regrasp/demo")]
    pub figures: PathBuf,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
}

pub fn run(a: Args) -> Result<ExitCode> {
    anyhow::ensure!(a.loops > 0, "--loops must be at least 1");
    anyhow::ensure!(a.rate > 0.0, "--rate must be > 0 for the demo");
    let source = scenes_or(a.recording.as_deref(), &a.sample)?;
    // A prefix of our own, so the demo never disturbs a running pipeline.
    let mut pipeline_args = a.pipeline.clone();
    let prefix = pipeline_args
        .prefix
        .clone()
        .unwrap_or_else(|| format!("demo_{}", std::process::id()));
    pipeline_args.prefix = Some(prefix.clone());
    let p = pipeline_args.open("regrasp-demo")?;

    // The stages of the config, if it has any, run under a launcher child.
    let launcher_child = if p.config.processes.is_empty() {
        eprintln!(
            "{} lists no stage processes yet: replaying into the monitor only",
            p.config.file.display()
        );
        None
    } else {
        Some(start_launcher(&p.config.file, &prefix)?)
    };

    let service = super::common::pick_service(
        &p,
        &pipeline_args,
        None,
        shared_types::TopicKind::StereoFrame,
        true,
    )?;
    let frames_per_loop = scan(&source)?;
    let play_s = frames_per_loop.last_s * a.loops as f64 / a.rate;
    let opts = ReplayOptions {
        source: source.clone(),
        rate: a.rate,
        looped: a.loops > 1,
        start_offset_s: 0.0,
        paused: false,
        folder_fps: 10.0,
        wait_subscribers: Some(1),
        max_frames: Some(frames_per_loop.frames * a.loops as u64),
        progress: false,
        mounted_pose: super::common::mounted_pose(&a.pipeline.config, None)?,
    };
    let classes = object_classes(&p.config);
    let scenes = super::demo_scenes::SceneCollector::start(&p.config, &p.names, classes)?;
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
    // In a terminal the table redraws in place; piped (or `--json`), only the final one prints.
    let terminal = std::io::stdout().is_terminal();
    let mopts = MonitorOptions {
        services: vec![],
        window_s: play_s.max(1.0) + 2.0,
        refresh_s: 1.0,
        duration_s: Some(play_s + 1.5),
        redraw: terminal && !a.json,
        quiet: a.json || !terminal,
    };
    let report = monitor::monitor(&p.node, &p.config, &p.names, &mopts);
    let replayed = replayer
        .join()
        .map_err(|_| anyhow::anyhow!("the replay thread panicked"))?;
    if let Some(child) = launcher_child {
        stop_launcher(child);
    }
    let mut scenes = scenes.finish()?;
    let report = report?;
    let replayed = replayed?;
    // each scene's regrasp performed in the simulation (see `demo_regrasp`)
    match super::demo_regrasp::simulate(&source, &a.pipeline.config)? {
        Some(outcomes) => super::demo_scenes::attach_regrasps(&mut scenes, &outcomes),
        None => eprintln!(
            "{}: no ground truth, so no simulated regrasps (plans only)",
            source.display()
        ),
    }
    let figures = write_figures(&source, &scenes, &a.figures, &a.pipeline.config)?;
    for f in &figures {
        eprintln!("wrote {}", f.display());
    }
    if a.json {
        super::common::print_json(&serde_json::json!({
            "frames": replayed.frames,
            "elapsed_s": replayed.elapsed_s,
            "scenes": scenes,
            "monitor": report,
        }))?;
    } else {
        super::common::print_text(&format!(
            "--- demo: {} frame(s) replayed in {:.1} s\n{}\n{}",
            replayed.frames,
            replayed.elapsed_s,
            super::demo_scenes::render(&scenes),
            report.render()
        ))?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The paper's Fig. 2 of the first scene of each object (stereo and perception run again on
/// its frame, offline, as `regrasp inspect` does) and the scenes' latency distribution.
fn write_figures(
    source: &std::path::Path,
    scenes: &[super::demo_scenes::SceneRow],
    dir: &std::path::Path,
    config: &std::path::Path,
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut written = Vec::new();
    let latencies: Vec<f64> = scenes
        .iter()
        .filter_map(|r| r.latency_ms.map(|l| l * 1e3))
        .collect();
    if !latencies.is_empty() {
        let path = dir.join("latency.png");
        let panels = [crate::plot::Panel {
            title: format!("capture -> plan, {} scenes", latencies.len()),
            series: vec![crate::plot::Series {
                name: "capture -> plan",
                samples_us: &latencies,
            }],
        }];
        crate::plot::latency_cdfs(&path, "regrasp demo", &panels)?;
        written.push(path);
    }
    // The first scene of each object, by frame index in the recording (seq 1 = frame 0).
    let mut picked: Vec<(u64, &str)> = Vec::new();
    for r in scenes {
        if r.object != "-" && !picked.iter().any(|(_, o)| *o == r.object) {
            picked.push((r.seq.saturating_sub(1), &r.object));
        }
    }
    if picked.is_empty() {
        return Ok(written);
    }
    let (stereo, perception, models) = super::perceive::load_stages(config)?;
    let mut pipeline = eval::grasp::FramePipeline::new(stereo, perception, models)?;
    let mut src = recording::FrameSource::open(source, 10.0)?;
    let mut pair = recording::StereoPair::default();
    let mut index = 0u64;
    while src.next_into(&mut pair)? {
        if let Some((_, object)) = picked.iter().find(|(i, _)| *i == index) {
            let out = pipeline
                .run(&pair)
                .with_context(|| format!("{}: frame {index}", source.display()))?;
            let path = dir.join(format!("fig2_scene{}_{object}.png", index + 1));
            crate::fig2::write(
                &path,
                &crate::fig2::Frame::of(
                    &pair,
                    &out.perception,
                    pipeline.perceiver(),
                    pipeline.pose_of(&pair),
                ),
            )?;
            written.push(path);
        }
        index += 1;
    }
    Ok(written)
}

/// The perception model's class names (index = the hypotheses' `object_class`), from the
/// perception process's `grasp_model` setting; none (classes shown as `unknown`) when it
/// cannot be read, which the perception process itself reports.
fn object_classes(cfg: &runtime::config::PipelineConfig) -> Vec<String> {
    let model = cfg
        .processes
        .iter()
        .find_map(|p| {
            p.settings
                .get("grasp_model")
                .and_then(|v| v.as_str())
                .map(String::from)
        })
        .unwrap_or_else(|| "models/grasps.json".into());
    let path = cfg
        .file
        .parent()
        .unwrap_or(std::path::Path::new("."))
        .join(model);
    match perception::synthesis::GraspSynthesis::load(&path) {
        Ok(g) => g.classes().to_vec(),
        Err(e) => {
            tracing::warn!("object names unknown: {}: {e}", path.display());
            Vec::new()
        }
    }
}

/// `regrasp launch CONFIG --prefix PREFIX` as a child, once it reports every process ready.
/// Its status lines go to stderr: stdout carries the caller's report (`--json`).
pub(super) fn start_launcher(
    config: &std::path::Path,
    prefix: &str,
) -> Result<launcher::child::Child> {
    let exe = std::env::current_exe().context("locating the regrasp binary")?;
    let args = vec![
        "launch".to_string(),
        config.display().to_string(),
        "--prefix".into(),
        prefix.to_string(),
    ];
    use std::os::fd::AsFd;
    let stderr = std::io::stderr().as_fd().try_clone_to_owned()?;
    let mut child = launcher::child::spawn_with_stdout(&exe, &args, true, stderr.into())?;
    loop {
        match child.read_ready() {
            launcher::child::ReadyState::Ready => return Ok(child),
            launcher::child::ReadyState::Closed => {
                launcher::child::wait(child.pid);
                anyhow::bail!("the pipeline did not start (see above)")
            }
            launcher::child::ReadyState::Pending => {}
        }
    }
}

/// Stops a launcher child (SIGTERM: it stops its processes) and reaps it.
pub(super) fn stop_launcher(child: launcher::child::Child) {
    child.signal(launcher::child::Signal::SIGTERM);
    launcher::child::wait(child.pid);
}

/// What one pass over a recording holds.
pub(super) struct Scan {
    pub frames: u64,
    /// Time of the last frame from the first, s.
    pub last_s: f64,
    pub width: u32,
    pub height: u32,
}

impl Scan {
    /// The recording's own frame rate (`fallback` for a one-frame source).
    pub fn rate_hz(&self, fallback: f64) -> f64 {
        if self.frames > 1 && self.last_s > 0.0 {
            (self.frames - 1) as f64 / self.last_s
        } else {
            fallback
        }
    }
}

/// What a whole-pipeline bench starts from: its recording, scanned, and the pipeline opened
/// under a prefix of its own (`TAG_<pid>` unless `--prefix` names one), so it never disturbs a
/// running pipeline.
pub(super) struct BenchSetup {
    pub source: PathBuf,
    pub scan: Scan,
    pub args: super::common::PipelineArgs,
    pub prefix: String,
    pub p: super::common::Pipeline,
}

pub(super) fn bench_setup(
    recording: Option<&std::path::Path>,
    sample: &std::path::Path,
    pipeline: &super::common::PipelineArgs,
    tag: &str,
) -> Result<BenchSetup> {
    let source = scenes_or(recording, sample)?;
    let scan = scan(&source)?;
    let mut args = pipeline.clone();
    let prefix = args
        .prefix
        .clone()
        .unwrap_or_else(|| format!("{tag}_{}", std::process::id()));
    args.prefix = Some(prefix.clone());
    let p = args.open(&format!("regrasp-{tag}"))?;
    Ok(BenchSetup {
        source,
        scan,
        args,
        prefix,
        p,
    })
}

/// Reads `source` once (frame count, span, size), so errors show before anything starts.
pub(super) fn scan(source: &std::path::Path) -> Result<Scan> {
    let mut src = recording::FrameSource::open(source, 10.0)?;
    let mut pair = recording::StereoPair::default();
    let mut scan = Scan {
        frames: 0,
        last_s: 0.0,
        width: 0,
        height: 0,
    };
    while src.next_into(&mut pair)? {
        scan.frames += 1;
        scan.last_s = pair.time_ns as f64 / 1e9;
        (scan.width, scan.height) = (pair.width, pair.height);
    }
    anyhow::ensure!(scan.frames > 0, "{}: no frames", source.display());
    Ok(scan)
}

/// The demo's recording (`sample`) unless `recording` is given: generated on first use.
pub(super) fn scenes_or(
    recording: Option<&std::path::Path>,
    sample: &std::path::Path,
) -> Result<PathBuf> {
    match recording {
        Some(r) => Ok(r.to_path_buf()),
        None => {
            let synth = demo_synth_args(sample)?;
            let (world, lib, params) = synth::cli::load(&synth.scene)?;
            let fingerprint = format!(
                "{:016x}",
                synth::render_fingerprint(format_args!("{world:?}|{params:?}|{lib:?}"))
            );
            let stamp = fingerprint_path(sample);
            if !is_current(sample, &fingerprint) {
                eprintln!(
                    "generating {} (20 scenes of the paper objects{})",
                    sample.display(),
                    if sample.is_file() {
                        "; the objects, camera or robot changed since the last one"
                    } else {
                        ", once"
                    }
                );
                write_scenes(sample, synth)?;
                std::fs::write(&stamp, format!("{fingerprint}\n"))
                    .with_context(|| format!("writing {}", stamp.display()))?;
            }
            Ok(sample.to_path_buf())
        }
    }
}

/// Beside the demo's recording: the fingerprint of what it was rendered from.
fn fingerprint_path(sample: &std::path::Path) -> PathBuf {
    sample.with_extension("mcap.fingerprint")
}

/// Whether `sample` exists and was rendered from what `fingerprint` names.
fn is_current(sample: &std::path::Path, fingerprint: &str) -> bool {
    sample.is_file()
        && std::fs::read_to_string(fingerprint_path(sample)).is_ok_and(|s| s.trim() == fingerprint)
}

/// `regrasp synth` options of the demo's recording, written under a temporary name first.
fn demo_synth_args(path: &std::path::Path) -> Result<synth::cli::SynthArgs> {
    use clap::Parser as _;
    #[derive(clap::Parser)]
    struct Synth {
        #[command(flatten)]
        args: synth::cli::SynthArgs,
    }
    let tmp_arg = path.with_extension("mcap.tmp").display().to_string();
    let argv = [
        "synth", "--scenes", "20", "--seed", "1", "--fps", "5", "-o", &tmp_arg,
    ];
    Ok(Synth::try_parse_from(argv)
        .context("demo scene options")?
        .args)
}

/// The demo's recording: 20 generated scenes of the objects in config/objects, 5 frames/s.
fn write_scenes(path: &std::path::Path, synth: synth::cli::SynthArgs) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    // Rendered under a temporary name, so an interrupted run never leaves a half recording
    // that the next demo would take for a finished one.
    let summary = synth::cli::render_recording(&synth)?;
    std::fs::rename(&synth.output, path).with_context(|| format!("writing {}", path.display()))?;
    eprintln!(
        "wrote {} ({})",
        path.display(),
        synth::cli::describe(&summary)
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_is_current_only_beside_its_own_fingerprint() {
        let dir = tempfile::tempdir().unwrap();
        let sample = dir.path().join("demo_scenes.mcap");
        assert!(!is_current(&sample, "00ab"), "no recording");
        std::fs::write(&sample, b"mcap").unwrap();
        assert!(
            !is_current(&sample, "00ab"),
            "a recording of unknown origin"
        );
        std::fs::write(fingerprint_path(&sample), "00ab\n").unwrap();
        assert!(is_current(&sample, "00ab"));
        assert!(!is_current(&sample, "00ac"), "rendered from other objects");
    }
}
