//! `monoscale eval`: odometry, depth and scale-factor evaluation. Each arm maps its arguments
//! to the library's options, makes one call, and prints JSON or a table.

use std::path::PathBuf;

use anyhow::Context as _;
use clap::{Args, Subcommand, ValueEnum};
use monoscale_eval::{
    Alignment, DepthOptions, DepthScaling, OdometryOptions, Protocol, plot, report,
};

/// Arguments of `monoscale eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    #[command(subcommand)]
    what: EvalCommand,
}

#[derive(Debug, Subcommand)]
enum EvalCommand {
    /// KITTI segment errors, ATE and RPE of an estimated trajectory (KITTI pose files).
    Odometry(OdometryArgs),
    /// Depth metrics (abs_rel .. a3) of predicted depth maps against ground truth.
    Depth(DepthArgs),
    /// Mean and standard deviation of per-frame scale factors (CSV `sequence,frame,scale_factor`).
    Scale(ScaleArgs),
    /// A training run's nets alone on a synthetic sequence, against its exact depth and road.
    Run(crate::eval_run::RunArgs),
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ProtocolArg {
    /// KITTI devkit: a segment start every 10 frames, all segments pooled.
    Kitti,
    /// The paper's code: a start at every frame, mean of the per-length means.
    Paper,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum AlignArg {
    /// No alignment (trajectories re-based on the first matched frame only).
    None,
    /// Least-squares scale.
    Scale,
    /// Rotation and translation (Umeyama).
    #[value(name = "6dof")]
    SixDof,
    /// Rotation, translation and scale (Umeyama).
    #[value(name = "7dof")]
    SevenDof,
}

#[derive(Debug, Args)]
struct OdometryArgs {
    /// Ground truth: a KITTI pose file (12 columns per row) or a TUM file (8 columns).
    #[arg(long)]
    gt: PathBuf,
    /// Estimate: a KITTI pose file (12 columns, or 13 with a leading frame index) or a TUM
    /// file, matched to the frames by its timestamps.
    #[arg(long)]
    est: PathBuf,
    /// The sequence's `times.txt` (one time per frame, seconds), for a TUM estimate against a
    /// KITTI ground truth.
    #[arg(long)]
    times: Option<PathBuf>,
    /// Segment protocol.
    #[arg(long, value_enum, default_value_t = ProtocolArg::Kitti)]
    protocol: ProtocolArg,
    /// Alignment of the estimate onto the ground truth before scoring.
    #[arg(long, value_enum, default_value_t = AlignArg::None)]
    align: AlignArg,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Write trajectory and segment-error plots (PNG and SVG) into this folder.
    #[arg(long)]
    plot: Option<PathBuf>,
}

impl OdometryArgs {
    fn to_options(&self) -> OdometryOptions {
        OdometryOptions {
            protocol: match self.protocol {
                ProtocolArg::Kitti => Protocol::Kitti,
                ProtocolArg::Paper => Protocol::Paper,
            },
            alignment: match self.align {
                AlignArg::None => Alignment::None,
                AlignArg::Scale => Alignment::Scale,
                AlignArg::SixDof => Alignment::Se3,
                AlignArg::SevenDof => Alignment::Sim3,
            },
            ..OdometryOptions::default()
        }
    }
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ScalingArg {
    /// Score metric predictions as they are.
    None,
    /// Per image, scale by median(gt) / median(pred).
    Median,
}

#[derive(Debug, Args)]
struct DepthArgs {
    /// Folder of ground-truth depth maps (KITTI 16-bit PNG or .npy, metres).
    #[arg(long)]
    gt: PathBuf,
    /// Folder of predicted depth maps with the same file stems (PNG or .npy, metres).
    #[arg(long)]
    pred: PathBuf,
    /// Scaling of predictions before scoring.
    #[arg(long, value_enum, default_value_t = ScalingArg::None)]
    scaling: ScalingArg,
    /// Scale each prediction by its own factor instead (for example camera-height factors):
    /// a CSV with the header `image,scale_factor`, `image` the ground-truth file stem.
    #[arg(long, value_name = "FILE", conflicts_with = "scaling")]
    scale_factors: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

impl DepthArgs {
    /// The options for the image pairs `pairs` (given factors are looked up by file stem).
    fn to_options(&self, pairs: &[(PathBuf, PathBuf)]) -> anyhow::Result<DepthOptions> {
        let scaling = match (&self.scale_factors, self.scaling) {
            (Some(csv), _) => {
                let factors = monoscale_eval::read_image_scale_factors(csv)
                    .context("reading per-image scale factors")?;
                DepthScaling::Given(monoscale_eval::factors_for_pairs(&factors, pairs, csv)?)
            }
            (None, ScalingArg::None) => DepthScaling::None,
            (None, ScalingArg::Median) => DepthScaling::Median,
        };
        Ok(DepthOptions {
            scaling,
            ..DepthOptions::default()
        })
    }
}

#[derive(Debug, Args)]
struct ScaleArgs {
    /// CSV with the header `sequence,frame,scale_factor`, one row per frame.
    #[arg(long)]
    csv: PathBuf,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Write the scale factor over frames (PNG and SVG) into this folder.
    #[arg(long)]
    plot: Option<PathBuf>,
}

/// Runs one `monoscale eval` subcommand.
pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    match args.what {
        EvalCommand::Odometry(a) => odometry(a),
        EvalCommand::Depth(a) => depth(a),
        EvalCommand::Scale(a) => scale(a),
        EvalCommand::Run(a) => crate::eval_run::run(a),
    }
}

fn odometry(args: OdometryArgs) -> anyhow::Result<()> {
    let times = match &args.times {
        Some(path) => Some(monoscale_data::kitti_odometry::read_times(path)?),
        None => None,
    };
    let eval = monoscale_eval::evaluate_odometry_files(
        &args.gt,
        &args.est,
        times.as_deref(),
        &args.to_options(),
    )
    .context("odometry evaluation failed")?;
    if let Some(dir) = &args.plot {
        plot::plot_odometry(&eval, dir).context("writing odometry plots")?;
    }
    print_report(&eval.report, args.json, report::odometry_table)
}

fn depth(args: DepthArgs) -> anyhow::Result<()> {
    let pairs = monoscale_eval::pair_depth_files(&args.gt, &args.pred)
        .context("depth evaluation failed")?;
    let report = monoscale_eval::evaluate_depth_pairs(&pairs, &args.to_options(&pairs)?)
        .context("depth evaluation failed")?;
    print_report(&report, args.json, report::depth_table)
}

fn scale(args: ScaleArgs) -> anyhow::Result<()> {
    let rows = monoscale_eval::read_scale_factors(&args.csv).context("reading scale factors")?;
    let report = monoscale_eval::scale_factor_stats(&rows)?;
    if let Some(dir) = &args.plot {
        plot::plot_scale_factors(&rows, dir).context("writing the scale-factor plot")?;
    }
    print_report(&report, args.json, report::scale_table)
}

/// Prints `report` as one JSON object (`json`) or as the table `table` makes.
fn print_report<R: serde::Serialize>(
    report: &R,
    json: bool,
    table: impl Fn(&R) -> String,
) -> anyhow::Result<()> {
    if json {
        println!(
            "{}",
            serde_json::to_string(report).context("serialising the report")?
        );
    } else {
        print!("{}", table(report));
    }
    Ok(())
}
