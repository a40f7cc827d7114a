//! The `monoscale` command line: thin glue that maps arguments to library calls
//! (docs/architecture.md, "Crates"). Each subcommand lives in its own module.

mod allocator;
mod bench;
mod bench_infer;
mod bench_isa;
mod bench_peers;
mod bench_train;
mod data;
mod demo;
mod eval;
mod eval_run;
mod experiment;
mod export;
mod infer;
mod synth;
mod train;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Metric monocular depth and visual odometry from a known camera height
/// (Wagstaff & Kelly, IROS 2021).
#[derive(Debug, Parser)]
#[command(name = "monoscale", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The paper's claim on the built-in synthetic world: stage 3 turns the committed unscaled
    /// model metric, scored with the nets alone.
    Demo(demo::DemoArgs),
    /// Inspect datasets: open one with the reader training would use and report what it found.
    Data(data::DataArgs),
    /// Evaluate odometry, depth or scale factors against ground truth.
    Eval(eval::EvalArgs),
    /// The paper's Tables I-V (scale factor, ablation, depth, odometry, retraining) from
    /// training runs on a synthetic world or KITTI odometry.
    Experiment(experiment::ExperimentArgs),
    /// Time the networks and a full training step (and compare them with PyTorch).
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// Export a run's nets (ONNX: depth, plane and egomotion with their heads in the graph).
    #[command(subcommand)]
    Export(export::ExportCommand),
    /// Render the built-in synthetic dataset (KITTI odometry layout, exact depth and poses).
    Synth(synth::SynthArgs),
    /// Metric depth, ground mask, scale factor and trajectory from a run's nets on your footage.
    Infer(infer::InferArgs),
    /// Train one of the paper's three stages (depth-pose, plane, scaled), or resume a run.
    Train(train::TrainArgs),
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Data(args) => data::run(args),
        Command::Demo(args) => demo::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Experiment(args) => experiment::run(args),
        Command::Bench(command) => bench::run(command),
        Command::Export(command) => export::run(command),
        Command::Synth(args) => synth::run(args),
        Command::Train(args) => train::run(args),
        Command::Infer(args) => infer::run(args),
    }
}

fn main() -> ExitCode {
    // Library warnings (frames skipped, static frames dropped) reach stderr; `RUST_LOG`
    // overrides the level.
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn"))
        .format_timestamp(None)
        .init();
    allocator::keep_freed_memory();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", error_chain(&err));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes, joined by ": ". Library errors already carry their cause's text
/// in their own message (so that they read well alone); a cause already written is skipped.
fn error_chain(err: &anyhow::Error) -> String {
    let mut text = err.to_string();
    for cause in err.chain().skip(1) {
        let cause = cause.to_string();
        if !text.contains(&cause) {
            text.push_str(": ");
            text.push_str(&cause);
        }
    }
    text
}
