//! `monoscale demo`: the paper's claim on the built-in synthetic world, with the networks alone
//! at test time (docs/architecture.md, "The demo").
//!
//! It renders the world, takes the unscaled model (the stage-1 depth and egomotion nets and the
//! stage-2 plane net the project trained with the `demo` preset and committed under
//! `models/demo`, or trains them with `--from-scratch`), trains stage 3 live with the
//! depth-scaling and translation-scaling losses, and scores both models on the held-out test
//! sequence against its exact depth, road mask and poses. Every step leaves its result in the
//! output folder, so a demo run again with the same `--out` continues where it stopped.

mod ablation;
mod pictures;
mod plan;
mod report;
mod stages;

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context as _;
use clap::Args;
use monoscale_geom::write_kitti_poses;
use monoscale_learn::device::DeviceSpec;
use monoscale_learn::infer::RunModel;

use crate::eval_run::{ALL_FRAMES, ScoringData, evaluate_model};
use plan::DemoPlan;
use report::{DemoReport, ModelReport};

/// Arguments of `monoscale demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output folder: the rendered world, the run folders, `report.md`, `report.json` and the
    /// pictures. Run again with the same folder to continue an interrupted demo.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// The folder holding the committed `depth-pose` and `plane` runs (default: `models/demo`
    /// of the source tree this binary was built from).
    #[arg(long, conflicts_with = "from_scratch")]
    models: Option<PathBuf>,
    /// Train all three stages here instead of starting from the committed checkpoints.
    #[arg(long)]
    from_scratch: bool,
    /// The same pipeline on a small world with a few iterations (for CI; its numbers mean
    /// little).
    #[arg(long)]
    quick: bool,
    /// Also train stage 3 with DS only, TS only, L_cam and no scale loss from the same start
    /// (the paper's Table II).
    #[arg(long)]
    ablation: bool,
    /// The device: cpu, cuda:N or wgpu.
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Print the report as one JSON object instead of the summary.
    #[arg(long)]
    json: bool,
}

/// Runs the demo.
pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let plan = DemoPlan::new(args.quick, args.from_scratch);
    let spec = args.device.parse::<DeviceSpec>()?;
    let (device, train_device) = (spec.device()?, spec.autodiff_device()?);
    let models = (!args.from_scratch).then(|| {
        let dir = args
            .models
            .clone()
            .unwrap_or_else(stages::default_models_dir);
        dir.canonicalize().unwrap_or(dir)
    });
    let out = plan.claim_output(&args.out, models.as_deref())?;

    let world = stages::render_world(&plan, &out)?;
    let (unscaled_runs, mut records) = match &models {
        None => stages::train_unscaled(&plan, &out, &world, &train_device)?,
        Some(dir) => stages::committed_unscaled(dir)?,
    };
    let scaled_run = out.join("scaled");
    records.push(stages::train_scaled(
        &plan,
        &scaled_run,
        &world,
        &unscaled_runs,
        monoscale_learn::train::ScaleLosses::PAPER,
        &train_device,
    )?);

    eprintln!("scoring both models on the test sequence with the nets alone");
    let unscaled_model =
        RunModel::load(&unscaled_runs.depth_pose, &device)?.with_plane_of(&unscaled_runs.plane)?;
    let scaled_model = RunModel::load(&scaled_run, &device)?;
    let world_data = ScoringData::open(&world)?;
    let unscaled = evaluate_model(
        &unscaled_model,
        &unscaled_runs.depth_pose,
        &world_data,
        None,
        ALL_FRAMES,
    )
    .context("scoring the unscaled model")?;
    let scaled = evaluate_model(&scaled_model, &scaled_run, &world_data, None, ALL_FRAMES)
        .context("scoring the scaled model")?;
    for (name, evaluation) in [("unscaled", &unscaled), ("scaled", &scaled)] {
        if let Some(odometry) = &evaluation.odometry {
            let path = out.join(format!("trajectory_{name}.txt"));
            write_kitti_poses(&path, &odometry.trajectory)?;
        }
    }
    let figures = pictures::draw(
        &out,
        &world_data,
        (&unscaled_model, &unscaled),
        (&scaled_model, &scaled),
        &scaled_run,
    )?;
    let ablation = if args.ablation {
        Some(ablation::run(
            &plan,
            &out,
            &world_data,
            &unscaled_runs,
            (&scaled_run, &scaled),
            (&device, &train_device),
        )?)
    } else {
        None
    };
    let report = DemoReport::new(
        &plan,
        records,
        ModelReport::from_evaluation(&unscaled)?,
        ModelReport::from_evaluation(&scaled)?,
        ablation,
        figures,
        started.elapsed().as_secs_f64(),
    );
    report.write(&out)?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        report.print_summary(&out);
    }
    Ok(())
}

/// Where the unscaled model's two runs are.
#[derive(Debug, Clone)]
pub struct UnscaledRuns {
    /// The stage-1 (depth + egomotion) run.
    pub depth_pose: PathBuf,
    /// The stage-2 (plane net) run trained on it.
    pub plane: PathBuf,
}
