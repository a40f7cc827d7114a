//! `monoscale experiment`: the paper's Tables I–V in one command each, from training runs
//! scored with their nets alone on a synthetic world or a KITTI odometry root
//! (docs/architecture.md, "Experiments").
//!
//! Every number comes from the evaluator `monoscale eval run` uses ([`evaluate_model`]), one
//! evaluation per run and sequence; the tables only arrange them in the paper's rows and
//! columns and print them as markdown (or JSON), and `--out` writes markdown, CSV and JSON.

mod tables;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use monoscale_eval::{Alignment, ResultTable};
use monoscale_geom::{Trajectory, read_kitti_poses, read_trajectory, write_atomic};
use monoscale_learn::device::DeviceSpec;

use crate::eval_run::{RunEvaluation, ScoringData, evaluate_model, load_model, score_trajectory};
use tables::ExternalScore;

/// Which of the paper's tables to make.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Experiment {
    /// Table I: the plane-fit scale factor per sequence (mean and std over frames).
    ScaleFactor,
    /// Table II: the scale-loss ablation (scale factor and unscaled depth error per run).
    Ablation,
    /// Table III: depth with no scaling, camera-height, DNet, RANSAC and median scaling.
    Depth,
    /// Table IV: odometry per sequence with predicted and with exact orientation, DNet
    /// rescaling and scale alignment, and external trajectories.
    Vo,
    /// Table V: before and after online retraining in a new place.
    Retrain,
}

impl Experiment {
    /// The command-line name, also the stem of the files `--out` writes.
    fn name(self) -> &'static str {
        match self {
            Self::ScaleFactor => "scale-factor",
            Self::Ablation => "ablation",
            Self::Depth => "depth",
            Self::Vo => "vo",
            Self::Retrain => "retrain",
        }
    }

    /// Whether the table has one column group per sequence (else it scores one sequence).
    fn per_sequence(self) -> bool {
        matches!(self, Self::ScaleFactor | Self::Vo)
    }
}

/// Arguments of `monoscale experiment`.
#[derive(Debug, Args)]
pub struct ExperimentArgs {
    /// The table to make.
    #[arg(value_enum)]
    experiment: Experiment,
    /// A synthetic world written by `monoscale synth` (or `monoscale demo`) at the runs'
    /// image size (exact depth, road and poses), or a KITTI odometry root (poses: Tables I
    /// and IV; the depth and mask cells stay empty).
    #[arg(long)]
    data: PathBuf,
    /// A run to score, as `RUN` or `LABEL=RUN` (repeat for each row; the label defaults to
    /// the folder's name, and in the ablation to the run's scale losses).
    #[arg(long = "run", required = true)]
    runs: Vec<String>,
    /// The plane net for runs that have none (a stage-1 run takes its stage-2 run's).
    #[arg(long)]
    plane: Option<PathBuf>,
    /// Sequences to score, comma-separated (default: the world's test split). Tables II, III
    /// and V score one.
    #[arg(long, value_delimiter = ',')]
    sequences: Vec<u32>,
    /// Score at most this many frames per sequence (0: all).
    #[arg(long, default_value_t = 0)]
    frames: usize,
    /// For `vo`: an outside trajectory as `LABEL=SEQUENCE:FILE` (KITTI poses, 12 or 13
    /// columns, or TUM with the timestamps of the sequence's `times.txt`); scored after a
    /// least-squares scale alignment, as the paper scores monocular ORB-SLAM2.
    #[arg(long = "trajectory")]
    trajectories: Vec<String>,
    /// Also write the table as `<experiment>.md`, `.csv` and `.json` into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the table as JSON instead of markdown.
    #[arg(long)]
    json: bool,
    /// The device: cpu, cuda:N or wgpu.
    #[arg(long, default_value = "cpu")]
    device: String,
}

/// A run to score and the label of its rows.
#[derive(Debug, Clone, PartialEq)]
struct RunSpec {
    label: Option<String>,
    path: PathBuf,
}

impl RunSpec {
    /// Parses `RUN` or `LABEL=RUN`.
    fn parse(text: &str) -> anyhow::Result<Self> {
        let (label, path) = match text.split_once('=') {
            Some((label, path)) if !label.trim().is_empty() => {
                (Some(label.trim().to_string()), path)
            }
            Some(_) => bail!("--run {text}: the label before '=' is empty (expected LABEL=RUN)"),
            None => (None, text),
        };
        if path.trim().is_empty() {
            bail!("--run {text}: no run folder given (expected RUN or LABEL=RUN)");
        }
        Ok(Self {
            label,
            path: PathBuf::from(path),
        })
    }
}

/// An outside trajectory for Table IV, as read.
#[derive(Debug)]
struct ExternalTrajectory {
    /// The row label.
    label: String,
    /// The sequence it belongs to.
    sequence: u32,
    /// The file it came from.
    path: PathBuf,
    /// Its poses, with the frame index of each row.
    trajectory: Trajectory,
}

/// One run's evaluations, by sequence.
pub struct ScoredRun {
    /// The row label.
    pub label: String,
    /// The evaluation of each sequence scored.
    pub by_sequence: BTreeMap<u32, RunEvaluation>,
}

/// Runs `monoscale experiment`.
pub fn run(args: ExperimentArgs) -> anyhow::Result<()> {
    let specs = args
        .runs
        .iter()
        .map(|r| RunSpec::parse(r))
        .collect::<anyhow::Result<Vec<_>>>()?;
    if !args.trajectories.is_empty() && args.experiment != Experiment::Vo {
        bail!("--trajectory rows belong to the vo table (Table IV)");
    }
    let data = ScoringData::open(&args.data)?;
    let sequences = chosen_sequences(args.experiment, &args.sequences, &data)?;
    let externals = args
        .trajectories
        .iter()
        .map(|t| score_external(&read_external(t, &data)?, &data, &sequences))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let device = args.device.parse::<DeviceSpec>()?.device()?;
    let scored = score_runs(
        &specs,
        args.plane.as_deref(),
        &data,
        &sequences,
        args.frames,
        args.experiment,
        &device,
    )?;
    let table = tables::make(
        args.experiment,
        &scored,
        &sequences,
        &externals,
        data.segments_m(),
        &data.describe(args.frames, &sequences),
    )?;
    if let Some(out) = &args.out {
        write_table(out, args.experiment.name(), &table)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&table)?);
    } else {
        print!("{}", table.to_markdown());
    }
    Ok(())
}

/// The sequences the table scores: those given, else the world's test split; Tables II, III
/// and V take exactly one.
fn chosen_sequences(
    experiment: Experiment,
    given: &[u32],
    data: &ScoringData,
) -> anyhow::Result<Vec<u32>> {
    let sequences = if given.is_empty() {
        data.default_sequences()?
    } else {
        given.to_vec()
    };
    if sequences.is_empty() {
        bail!(
            "{}: no default sequences (a KITTI root, or a world without a test split): give \
             --sequences",
            data.path().display()
        );
    }
    if !experiment.per_sequence() && sequences.len() != 1 {
        bail!(
            "the {} table scores one sequence; got {} ({}): give one with --sequences",
            experiment.name(),
            sequences.len(),
            sequences
                .iter()
                .map(|s| format!("{s:02}"))
                .collect::<Vec<_>>()
                .join(",")
        );
    }
    Ok(sequences)
}

/// Loads each run (with `plane` for those that have no plane net) and scores it on every
/// sequence, with a progress bar over the evaluations.
fn score_runs(
    specs: &[RunSpec],
    plane: Option<&Path>,
    data: &ScoringData,
    sequences: &[u32],
    max_frames: usize,
    experiment: Experiment,
    device: &burn::tensor::Device,
) -> anyhow::Result<Vec<ScoredRun>> {
    let bar = ProgressBar::new((specs.len() * sequences.len()) as u64).with_style(
        ProgressStyle::with_template("{msg:40} {bar:30} {pos}/{len} [{elapsed} < {eta}]")
            .context("progress bar template")?,
    );
    let mut scored = Vec::with_capacity(specs.len());
    for spec in specs {
        let model = load_model(&spec.path, plane, device)?;
        let label = spec
            .label
            .clone()
            .unwrap_or_else(|| tables::default_label(experiment, &model, &spec.path));
        if scored.iter().any(|s: &ScoredRun| s.label == label) {
            bail!("two runs are labelled {label:?}: give each a label with --run LABEL=RUN");
        }
        let mut by_sequence = BTreeMap::new();
        for &sequence in sequences {
            bar.set_message(format!("{label}, sequence {sequence:02}"));
            let evaluation = evaluate_model(&model, &spec.path, data, Some(sequence), max_frames)
                .with_context(|| {
                format!("scoring {} on sequence {sequence:02}", spec.path.display())
            })?;
            by_sequence.insert(sequence, evaluation);
            bar.inc(1);
        }
        scored.push(ScoredRun { label, by_sequence });
    }
    bar.finish_and_clear();
    Ok(scored)
}

/// Parses `LABEL=SEQUENCE:FILE` and reads the file (KITTI or TUM); TUM timestamps become the
/// frames of the sequence's `times.txt` they fall on.
fn read_external(text: &str, data: &ScoringData) -> anyhow::Result<ExternalTrajectory> {
    let expected = "expected LABEL=SEQUENCE:FILE, e.g. orb-slam2=05:orb05.txt";
    let (label, rest) = text
        .split_once('=')
        .with_context(|| format!("--trajectory {text}: {expected}"))?;
    let (sequence, file) = rest
        .split_once(':')
        .with_context(|| format!("--trajectory {text}: {expected}"))?;
    let sequence: u32 = sequence
        .trim()
        .parse()
        .with_context(|| format!("--trajectory {text}: sequence {sequence:?} is not a number"))?;
    if label.trim().is_empty() || file.trim().is_empty() {
        bail!("--trajectory {text}: {expected}");
    }
    let path = PathBuf::from(file);
    let mut trajectory = read_trajectory(&path)
        .with_context(|| format!("reading the trajectory {}", path.display()))?;
    if let (Some(times), None) = (&trajectory.timestamps_s, &trajectory.frame_indices) {
        let frames = data
            .frames_of_timestamps(sequence, times)
            .with_context(|| format!("matching {} to its frames", path.display()))?;
        trajectory.frame_indices = Some(frames);
    }
    Ok(ExternalTrajectory {
        label: label.trim().to_string(),
        sequence,
        path,
        trajectory,
    })
}

/// Scores an outside trajectory against the world's poses of its sequence, after a
/// least-squares scale alignment.
fn score_external(
    external: &ExternalTrajectory,
    data: &ScoringData,
    sequences: &[u32],
) -> anyhow::Result<ExternalScore> {
    if !sequences.contains(&external.sequence) {
        bail!(
            "--trajectory {}: sequence {:02} is not among the sequences scored",
            external.path.display(),
            external.sequence
        );
    }
    let gt_path = data
        .path()
        .join("poses")
        .join(format!("{:02}.txt", external.sequence));
    let gt = read_kitti_poses(&gt_path)?;
    let name = external.path.display().to_string();
    let scored = score_trajectory(
        &gt,
        &gt_path,
        &external.trajectory,
        &name,
        Alignment::Scale,
        data.segments_m(),
    )?;
    Ok(ExternalScore {
        label: external.label.clone(),
        sequence: external.sequence,
        report: scored.report,
    })
}

/// Writes `<name>.md`, `.csv` and `.json` into `out`, each atomically.
fn write_table(out: &Path, name: &str, table: &ResultTable) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    write_atomic(
        &out.join(format!("{name}.md")),
        table.to_markdown().as_bytes(),
    )?;
    write_atomic(&out.join(format!("{name}.csv")), table.to_csv()?.as_bytes())?;
    write_atomic(
        &out.join(format!("{name}.json")),
        serde_json::to_string_pretty(table)?.as_bytes(),
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_specs_parse_with_and_without_labels() {
        assert_eq!(
            RunSpec::parse("runs/a").unwrap(),
            RunSpec {
                label: None,
                path: "runs/a".into()
            }
        );
        let labelled = RunSpec::parse("DS+TS=runs/a").unwrap();
        assert_eq!(labelled.label.as_deref(), Some("DS+TS"));
        assert_eq!(labelled.path, PathBuf::from("runs/a"));
        assert!(RunSpec::parse("=runs/a").is_err());
        assert!(RunSpec::parse("label=").is_err());
    }

    #[test]
    fn external_trajectories_name_what_is_wrong() {
        let dir = tempfile::tempdir().unwrap();
        let seq = dir.path().join("sequences/05");
        std::fs::create_dir_all(&seq).unwrap();
        std::fs::write(seq.join("times.txt"), "0.0\n0.1036\n0.2072\n").unwrap();
        let data = ScoringData::open(dir.path()).unwrap();
        let tum = dir.path().join("orb.tum");
        std::fs::write(&tum, "0.0 0 0 0 0 0 0 1\n0.2072 0 0 1 0 0 0 1\n").unwrap();
        let spec = format!("orb=5:{}", tum.display());
        let t = read_external(&spec, &data).unwrap();
        assert_eq!((t.label.as_str(), t.sequence), ("orb", 5));
        assert_eq!(t.trajectory.frame_indices, Some(vec![0, 2]));
        std::fs::write(&tum, "0.0 0 0 0 0 0 0 1\n5.0 0 0 1 0 0 0 1\n").unwrap();
        let err = format!("{:#}", read_external(&spec, &data).unwrap_err());
        assert!(err.contains("timestamp 5 s is no frame's"), "{err}");
        let err = read_external("orb:5", &data).unwrap_err().to_string();
        assert!(err.contains("LABEL=SEQUENCE:FILE"), "{err}");
        let err = read_external("orb=x5:f.txt", &data)
            .unwrap_err()
            .to_string();
        assert!(err.contains("\"x5\" is not a number"), "{err}");
        let missing = dir.path().join("none.txt");
        let err = read_external(&format!("orb=5:{}", missing.display()), &data)
            .unwrap_err()
            .to_string();
        assert!(err.contains("none.txt"), "{err}");
    }
}
