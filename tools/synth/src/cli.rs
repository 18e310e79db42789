//! `regrasp synth` and `regrasp synth dataset`: clap arguments and their implementations, for
//! the `regrasp` dispatcher (`Synth(a) => synth::cli::run_synth(&a)`; `run_synth` runs the
//! `dataset` subcommand too).

use crate::camera::StereoCamera;
use crate::dataset::{DatasetOptions, write_dataset};
use crate::objects::{ObjectLibrary, Placement};
use crate::record::{RecordOptions, write_recording};
use crate::scene::{Direction, SceneParams, World};
use anyhow::Context;
use recording::mcap_write::Compression;
use std::path::PathBuf;

/// What a scene run needs: objects, camera, robot and sampling.
#[derive(Debug, Clone, clap::Args)]
pub struct SceneArgs {
    /// Object files or folders of them (comma-separated or repeated); YCB side files live in
    /// config/objects/ycb and need --data-root.
    #[arg(long, value_delimiter = ',', default_value = "config/objects")]
    pub objects: Vec<PathBuf>,
    /// Root that mesh paths of object files are relative to.
    #[arg(long, default_value = "../shared/data")]
    pub data_root: PathBuf,
    /// Camera file [default: config/camera.toml, or the equal built-in camera when that file is
    /// absent]. A file given here must exist.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Robot file, for the table and shoulders [default: config/robot.toml, or the equal
    /// built-in HERB model when that file is absent]. A file given here must exist.
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Number of scenes.
    #[arg(long, default_value_t = 10)]
    pub scenes: u32,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Which arm picks the object up: right-to-left or left-to-right.
    #[arg(long, default_value_t = Direction::RightToLeft)]
    pub direction: Direction,
    /// Extra boxes and cylinders on the table.
    #[arg(long, default_value_t = 0)]
    pub clutter: usize,
    /// Force a placement (default: random among those the object allows).
    #[arg(long, value_enum)]
    pub placement: Option<Placement>,
    /// Override the sensor noise (grey levels).
    #[arg(long)]
    pub noise: Option<f64>,
    /// Override the sensor blur (px).
    #[arg(long)]
    pub blur: Option<f64>,
    /// Render at this fraction of the camera's resolution (intrinsics scaled with it).
    #[arg(long, default_value_t = 1.0)]
    pub scale: f64,
    /// No progress bar.
    #[arg(long, short = 'q')]
    pub quiet: bool,
}

#[derive(Debug, Clone, clap::Subcommand)]
pub enum SynthCommand {
    /// Training sets (grasp points, object clouds, orientation database) in a folder.
    Dataset(DatasetArgs),
}

/// `regrasp synth`: random scenes as a replayable recording with ground truth.
#[derive(Debug, Clone, clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SynthArgs {
    #[command(subcommand)]
    pub command: Option<SynthCommand>,
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Output recording (MCAP).
    #[arg(short = 'o', long, default_value = "synth.mcap")]
    pub output: PathBuf,
    /// Chunk compression: none, lz4 or zstd.
    #[arg(long, default_value = "lz4")]
    pub compression: Compression,
    /// Frame rate of the recording's timestamps.
    #[arg(long, default_value_t = 10.0)]
    pub fps: f64,
}

/// `regrasp synth dataset`.
#[derive(Debug, Clone, clap::Args)]
pub struct DatasetArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Output folder.
    #[arg(short = 'o', long, default_value = "synth_dataset")]
    pub output: PathBuf,
    /// Fraction of scenes held out for testing (chosen by the seed).
    #[arg(long, default_value_t = 0.2)]
    pub test_fraction: f64,
    /// Grasp points per scene in the orientation database.
    #[arg(long, default_value_t = 20)]
    pub orientation_points: usize,
}

/// Loads the world and objects of a run.
pub fn load(args: &SceneArgs) -> anyhow::Result<(World, ObjectLibrary, SceneParams)> {
    // An explicit file must exist; the default one may be absent (a checkout without config/).
    let pick = |given: &Option<PathBuf>, default: &str| match given {
        Some(p) => Some(p.clone()),
        None => Some(PathBuf::from(default)).filter(|p| p.exists()),
    };
    let robot = match pick(&args.robot, "config/robot.toml") {
        Some(p) => robot::RobotConfig::from_toml_file(&p)
            .with_context(|| format!("loading {}", p.display()))?,
        None => robot::RobotConfig::default_herb(),
    };
    let (mut camera, camera_path) = if let Some(p) = pick(&args.camera, "config/camera.toml") {
        (StereoCamera::load(&p)?, p)
    } else {
        (
            StereoCamera::default_bumblebee(),
            PathBuf::from("<built-in camera>"),
        )
    };
    if let Some(n) = args.noise {
        anyhow::ensure!(n.is_finite() && n >= 0.0, "--noise must be >= 0, got {n}");
        camera.sensor.noise_sigma = n;
    }
    if let Some(b) = args.blur {
        anyhow::ensure!(b.is_finite() && b >= 0.0, "--blur must be >= 0, got {b}");
        camera.sensor.blur_sigma = b;
    }
    if !(args.scale > 0.0 && args.scale <= 4.0) {
        anyhow::bail!("--scale must be in (0, 4], got {}", args.scale);
    }
    if args.scale != 1.0 {
        camera = camera.scaled(args.scale);
    }
    let world = World::new(robot, camera, &camera_path)?;
    // Mesh paths resolve against the data root; only mesh objects need it to exist.
    let lib = ObjectLibrary::load(&args.objects, Some(&args.data_root))?;
    let params = SceneParams {
        direction: args.direction,
        clutter: args.clutter,
        placement: args.placement,
        ..SceneParams::default()
    };
    Ok((world, lib, params))
}

fn progress_bar(n: u32, quiet: bool, what: &str) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new(n as u64);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{msg} [{bar:40}] {pos}/{len} scenes, {elapsed} (eta {eta})",
    ) {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(what.to_string());
    pb
}

/// `regrasp synth` (and `regrasp synth dataset` when that subcommand is given).
pub fn run_synth(args: &SynthArgs) -> anyhow::Result<()> {
    if let Some(SynthCommand::Dataset(d)) = &args.command {
        return run_dataset(d);
    }
    let summary = render_recording(args)?;
    println!(
        "wrote {} ({}); replay with `regrasp replay {}`",
        args.output.display(),
        describe(&summary),
        args.output.display()
    );
    Ok(())
}

/// "N scenes, M messages; can 5, ...": what a recording holds.
pub fn describe(summary: &crate::record::RecordSummary) -> String {
    let per: Vec<String> = summary
        .per_object
        .iter()
        .map(|(n, k)| format!("{n} {k}"))
        .collect();
    format!(
        "{} scenes, {} messages; {}",
        summary.frames,
        summary.messages,
        per.join(", ")
    )
}

/// Renders the recording of `args` (its scene options and `-o`) without printing it.
pub fn render_recording(args: &SynthArgs) -> anyhow::Result<crate::record::RecordSummary> {
    let (world, lib, params) = load(&args.scene)?;
    let pb = progress_bar(args.scene.scenes, args.scene.quiet, "rendering");
    let summary = write_recording(
        &args.output,
        &world,
        &lib,
        &params,
        &RecordOptions {
            scenes: args.scene.scenes,
            seed: args.scene.seed,
            fps: args.fps,
            compression: args.compression,
        },
        |i| pb.set_position(i as u64),
    )
    .with_context(|| format!("writing {}", args.output.display()))?;
    pb.finish_and_clear();
    Ok(summary)
}

/// `regrasp synth dataset`.
pub fn run_dataset(args: &DatasetArgs) -> anyhow::Result<()> {
    let (world, lib, params) = load(&args.scene)?;
    let pb = progress_bar(args.scene.scenes, args.scene.quiet, "dataset");
    let m = write_dataset(
        &args.output,
        &world,
        &lib,
        &params,
        &DatasetOptions {
            scenes: args.scene.scenes,
            seed: args.scene.seed,
            test_fraction: args.test_fraction,
            orientation_points: args.orientation_points,
        },
        |i| pb.set_position(i as u64),
    )
    .with_context(|| format!("writing {}", args.output.display()))?;
    pb.finish_and_clear();
    let test = m
        .grasp_points
        .iter()
        .filter(|e| e.split == crate::dataset::Split::Test)
        .count();
    println!(
        "wrote {} ({} scenes: {} train, {} test; classes {:?}; {} orientation entries)",
        args.output.display(),
        m.scenes,
        m.scenes as usize - test,
        test,
        m.classes,
        m.orientations.iter().map(|o| o.2).sum::<usize>()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use std::path::Path;

    #[derive(Parser)]
    struct Cli {
        #[command(subcommand)]
        cmd: Cmd,
    }

    #[derive(clap::Subcommand)]
    enum Cmd {
        Synth(SynthArgs),
    }

    fn parse(args: &[&str]) -> SynthArgs {
        let Cmd::Synth(a) = Cli::try_parse_from(args).unwrap().cmd;
        a
    }

    #[test]
    fn parses_the_documented_command_lines() {
        let a = parse(&[
            "regrasp",
            "synth",
            "--objects",
            "a,b",
            "--scenes",
            "3",
            "--seed",
            "7",
            "-o",
            "rec.mcap",
            "--direction",
            "left-to-right",
            "--clutter",
            "2",
        ]);
        assert!(a.command.is_none());
        assert_eq!(a.scene.objects, [PathBuf::from("a"), PathBuf::from("b")]);
        assert_eq!((a.scene.scenes, a.scene.seed, a.scene.clutter), (3, 7, 2));
        assert_eq!(a.scene.direction, Direction::LeftToRight);
        assert_eq!(a.output, PathBuf::from("rec.mcap"));
        let a = parse(&[
            "regrasp",
            "synth",
            "dataset",
            "--scenes",
            "5",
            "-o",
            "out",
            "--test-fraction",
            "0.3",
        ]);
        let Some(SynthCommand::Dataset(d)) = a.command else {
            panic!("dataset subcommand")
        };
        assert_eq!((d.scene.scenes, d.test_fraction), (5, 0.3));
    }

    #[test]
    fn runs_end_to_end() {
        let cfg = crate::config_dir();
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("rec.mcap");
        let ds = dir.path().join("ds");
        let argv = |sub: &[&str], camera: &Path, output: &Path| -> Vec<String> {
            let mut v: Vec<String> = ["regrasp", "synth"]
                .iter()
                .chain(sub)
                .map(|s| s.to_string())
                .collect();
            for (k, p) in [
                ("--objects", cfg.join("objects")),
                ("--camera", camera.to_path_buf()),
                ("--robot", cfg.join("robot.toml")),
                ("-o", output.to_path_buf()),
            ] {
                v.push(k.into());
                v.push(p.display().to_string());
            }
            v.extend(["--scenes", "2", "--scale", "0.25", "-q"].map(String::from));
            v
        };
        let parse_v = |v: Vec<String>| parse(&v.iter().map(String::as_str).collect::<Vec<_>>());
        let camera = cfg.join("camera.toml");
        run_synth(&parse_v(argv(&[], &camera, &out))).unwrap();
        assert_eq!(crate::gt::read_ground_truth(&out).unwrap().len(), 2);
        run_synth(&parse_v(argv(&["dataset"], &camera, &ds))).unwrap();
        assert_eq!(crate::dataset::read_manifest(&ds).unwrap().scenes, 2);
        // A bad camera file is an error naming it and the key.
        let bad = dir.path().join("camera.toml");
        let text = std::fs::read_to_string(&camera)
            .unwrap()
            .replace("width = 640", "width = 640\nwidht = 1");
        std::fs::write(&bad, text).unwrap();
        let e = format!(
            "{:#}",
            run_synth(&parse_v(argv(&[], &bad, &out))).unwrap_err()
        );
        assert!(e.contains("camera.toml") && e.contains("widht"), "{e}");
    }
}
