//! `monoscale export onnx`: a training run's nets as ONNX models with their heads and input
//! normalisation inside the graph, and `model.json` describing them (docs/architecture.md,
//! "Export").

use std::path::PathBuf;

use clap::{Args, Subcommand};
use monoscale_learn::export::export_run;

/// What to export to.
#[derive(Debug, Subcommand)]
pub enum ExportCommand {
    /// depth.onnx, plane.onnx and egomotion.onnx (those the run has) and model.json.
    Onnx(OnnxArgs),
}

/// Arguments of `monoscale export onnx`.
#[derive(Debug, Args)]
pub struct OnnxArgs {
    /// The training run whose nets to export (its best nets, else its newest checkpoint).
    #[arg(long)]
    run: PathBuf,
    /// The output folder (new, empty, or an earlier export to replace).
    #[arg(long)]
    out: PathBuf,
    /// Image height of the exported graphs in pixels (a multiple of 32; default: the run's).
    #[arg(long)]
    height: Option<usize>,
    /// Image width of the exported graphs in pixels (a multiple of 32; default: the run's).
    #[arg(long)]
    width: Option<usize>,
}

/// Runs `monoscale export`: prints each written file.
pub fn run(command: ExportCommand) -> anyhow::Result<()> {
    match command {
        ExportCommand::Onnx(args) => {
            let exported = export_run(&args.run, &args.out, args.height, args.width)?;
            let (height, width) = exported.size;
            println!("exported at {height}x{width} (height x width):");
            for file in &exported.files {
                println!("{}", file.display());
            }
            Ok(())
        }
    }
}
