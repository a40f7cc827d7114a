//! `monoscale synth`: renders the built-in synthetic dataset in the KITTI odometry layout
//! (docs/architecture.md, "The synthetic world"), with a progress bar.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context as _;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use monoscale_data::synth::{
    DatasetManifest, DatasetOptions, World, WorldConfig, write_dataset, write_preview,
};

/// Arguments of `monoscale synth`.
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Output folder (created; must be empty unless --force).
    #[arg(long)]
    out: PathBuf,
    /// Number of sequences (the last is the test set, the one before it validation).
    #[arg(long, default_value_t = 6)]
    sequences: usize,
    /// Frames per sequence (10 Hz).
    #[arg(long, default_value_t = 400)]
    frames: usize,
    /// Image height, pixels (a multiple of 32).
    #[arg(long, default_value_t = 192)]
    height: u32,
    /// Image width, pixels (a multiple of 32).
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Camera height above the road, metres.
    #[arg(long, default_value_t = 1.70, allow_negative_numbers = true)]
    camera_height: f64,
    /// Dataset seed (each sequence's seed is derived from it).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Also render the right camera (image_3, 0.54 m baseline).
    #[arg(long)]
    stereo: bool,
    /// Small suspension pitch, roll and bounce (true values go to camera_motion.txt).
    #[arg(long)]
    suspension: bool,
    /// Write into a non-empty output folder: files of the same name are overwritten, and
    /// frames of an earlier dataset there beyond this one's are removed.
    #[arg(long)]
    force: bool,
    /// Also write a picture (frame, colour-mapped depth, ground mask) of the middle frame of
    /// sequence 00 to this PNG file.
    #[arg(long)]
    preview: Option<PathBuf>,
}

/// Runs `monoscale synth`.
pub fn run(args: SynthArgs) -> anyhow::Result<()> {
    let options = DatasetOptions {
        out_dir: args.out.clone(),
        world: WorldConfig {
            width: args.width,
            height: args.height,
            frames: args.frames,
            camera_height_m: args.camera_height,
            stereo: args.stereo,
            suspension: args.suspension,
            ..WorldConfig::default()
        },
        sequences: args.sequences,
        seed: args.seed,
        force: args.force,
    };
    let total = args.sequences.saturating_mul(args.frames) as u64;
    let start = Instant::now();
    let manifest = write_with_progress(&options)?;
    let secs = start.elapsed().as_secs_f64();
    if let Some(path) = &args.preview {
        let world = World::new(&options.world, manifest.sequence[0].seed)?;
        write_preview(&world, args.frames / 2, path)
            .with_context(|| format!("preview {}", path.display()))?;
    }
    let distance: f64 = manifest.sequence.iter().map(|s| s.distance_m).sum();
    println!(
        "wrote {} sequence(s) x {} frames of {}x{} to {} ({distance:.0} m driven) in {secs:.1} s ({:.1} frames/s)",
        args.sequences,
        args.frames,
        args.width,
        args.height,
        args.out.display(),
        total as f64 / secs.max(1e-9)
    );
    Ok(())
}

/// Renders and writes the dataset `options` describes, with a progress bar over all frames
/// (used by `monoscale synth` and `monoscale demo`).
pub fn write_with_progress(options: &DatasetOptions) -> anyhow::Result<DatasetManifest> {
    let total = options.sequences.saturating_mul(options.world.frames) as u64;
    let bar = ProgressBar::new(total).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} frames, {per_sec}, eta {eta}")
            .context("progress bar template")?,
    );
    let result = write_dataset(options, &|| bar.inc(1));
    bar.finish_and_clear();
    result.with_context(|| format!("synthetic dataset in {}", options.out_dir.display()))
}
