//! Scale-factor statistics (docs/architecture.md: `s = h_known / ĥ` per frame; report mean and
//! standard deviation) from a CSV with the header `sequence,frame,scale_factor`: one row per
//! frame, `sequence` a name (for example `09`), `frame` a non-negative integer, `scale_factor`
//! a positive number.

use std::io::Read;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::EvalError;
use crate::csv_rows::{ScaleFactorRecord, parse_rows};

/// The header the CSV must start with, in this order.
const HEADER: [&str; 3] = ["sequence", "frame", "scale_factor"];

/// One row of the scale-factor CSV.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
pub struct ScaleFactorRow {
    /// The sequence name.
    pub sequence: String,
    /// The frame index within the sequence.
    pub frame: usize,
    /// `h_known / ĥ` of this frame.
    pub scale_factor: f64,
}

impl ScaleFactorRecord for ScaleFactorRow {
    fn scale_factor(&self) -> f64 {
        self.scale_factor
    }
}

/// Statistics of one sequence.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SequenceScaleStats {
    /// The sequence name.
    pub sequence: String,
    /// How many frames it has.
    pub frames: usize,
    /// Mean scale factor.
    pub mean: f64,
    /// Standard deviation (population) of the scale factor.
    pub std: f64,
}

/// Statistics over all rows and per sequence (in order of first appearance); its JSON form is
/// what `monoscale eval scale --json` prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScaleReport {
    /// How many frames (rows) were read.
    pub frames: usize,
    /// Mean scale factor over all frames.
    pub mean: f64,
    /// Standard deviation (population) over all frames.
    pub std: f64,
    /// Per-sequence statistics.
    pub per_sequence: Vec<SequenceScaleStats>,
}

/// Reads a scale-factor CSV; see [`parse_scale_factors`].
pub fn read_scale_factors(path: &Path) -> Result<Vec<ScaleFactorRow>, EvalError> {
    let file = std::fs::File::open(path).map_err(EvalError::io(path))?;
    parse_scale_factors(file, path)
}

/// Parses the CSV (header `sequence,frame,scale_factor`, whitespace around fields allowed);
/// every error names `path` and the line. At least one row is required.
pub fn parse_scale_factors(
    reader: impl Read,
    path: &Path,
) -> Result<Vec<ScaleFactorRow>, EvalError> {
    let rows = parse_rows::<ScaleFactorRow>(reader, path, &HEADER)?;
    Ok(rows.into_iter().map(|(_, row)| row).collect())
}

/// Mean and population standard deviation of a non-empty set.
fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Writes `rows` as the CSV that [`read_scale_factors`] reads, atomically (a sequence name
/// holding a comma or a quote is quoted, so it reads back as it was).
pub fn write_scale_factors(path: &Path, rows: &[ScaleFactorRow]) -> Result<(), EvalError> {
    // Writing into memory fails only if the records do; report it as an I/O error on `path`.
    let csv_err = |e: csv::Error| EvalError::io(path)(e.into());
    let mut csv = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    csv.write_record(HEADER).map_err(csv_err)?;
    for r in rows {
        csv.write_record([
            r.sequence.clone(),
            r.frame.to_string(),
            r.scale_factor.to_string(),
        ])
        .map_err(csv_err)?;
    }
    let bytes = csv
        .into_inner()
        .map_err(|e| EvalError::io(path)(e.into_error()))?;
    Ok(monoscale_geom::write_atomic(path, &bytes)?)
}

/// Mean and standard deviation overall and per sequence; errors on no rows.
pub fn scale_factor_stats(rows: &[ScaleFactorRow]) -> Result<ScaleReport, EvalError> {
    if rows.is_empty() {
        return Err(EvalError::Invalid(
            "no scale factors to summarise".to_string(),
        ));
    }
    let all: Vec<f64> = rows.iter().map(|r| r.scale_factor).collect();
    let (mean, std) = mean_std(&all);
    let mut names: Vec<&str> = Vec::new();
    for r in rows {
        if !names.contains(&r.sequence.as_str()) {
            names.push(&r.sequence);
        }
    }
    let per_sequence = names
        .into_iter()
        .map(|name| {
            let values: Vec<f64> = rows
                .iter()
                .filter(|r| r.sequence == name)
                .map(|r| r.scale_factor)
                .collect();
            let (mean, std) = mean_std(&values);
            SequenceScaleStats {
                sequence: name.to_string(),
                frames: values.len(),
                mean,
                std,
            }
        })
        .collect();
    Ok(ScaleReport {
        frames: rows.len(),
        mean,
        std,
        per_sequence,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn parse(text: &str) -> Result<Vec<ScaleFactorRow>, EvalError> {
        parse_scale_factors(text.as_bytes(), Path::new("s.csv"))
    }

    #[test]
    fn stats_overall_and_per_sequence() {
        // 09: 1, 3 -> mean 2, std 1; 10: 4 -> mean 4, std 0; all: 1, 3, 4 -> mean 8/3,
        // var ((5/3)² + (1/3)² + (4/3)²) / 3 = (25 + 1 + 16) / 27 = 42/27.
        let rows = parse("sequence,frame,scale_factor\n09,0,1.0\n10, 0, 4\n09,1,3\n").unwrap();
        let r = scale_factor_stats(&rows).unwrap();
        assert_eq!(r.frames, 3);
        assert_relative_eq!(r.mean, 8.0 / 3.0, epsilon = 1e-15);
        assert_relative_eq!(r.std, (42.0f64 / 27.0).sqrt(), epsilon = 1e-15);
        assert_eq!(r.per_sequence[0].sequence, "09");
        assert_eq!(
            (
                r.per_sequence[0].mean,
                r.per_sequence[0].std,
                r.per_sequence[0].frames
            ),
            (2.0, 1.0, 2)
        );
        assert_eq!((r.per_sequence[1].mean, r.per_sequence[1].std), (4.0, 0.0));
    }

    #[test]
    fn written_factors_read_back_unchanged() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("factors.csv");
        let rows = vec![
            ScaleFactorRow {
                sequence: "00".into(),
                frame: 0,
                scale_factor: 2.702_702_702_7,
            },
            ScaleFactorRow {
                sequence: "01".into(),
                frame: 7,
                scale_factor: 0.5,
            },
            ScaleFactorRow {
                sequence: "drive \"a\", left".into(),
                frame: 3,
                scale_factor: 1.0 / 3.0,
            },
        ];
        write_scale_factors(&path, &rows).unwrap();
        assert_eq!(read_scale_factors(&path).unwrap(), rows);
    }

    #[test]
    fn bad_rows_name_file_and_line() {
        // (text, the error's start, a part of the message)
        for (text, starts, contains) in [
            (
                "sequence,frame,scale_factor\n09,0,1.0\n09,1,abc\n",
                "s.csv:3:",
                "",
            ),
            (
                "sequence,frame,scale_factor\n09,0,NaN\n",
                "s.csv:2:",
                "positive",
            ),
            (
                "sequence,frame,scale_factor\n09,0,-1\n",
                "s.csv:2:",
                "positive",
            ),
            (
                "seq,frame,s\n09,0,1\n",
                "s.csv:1:",
                "sequence,frame,scale_factor",
            ),
            ("sequence,frame,scale_factor\n09,0\n", "s.csv:2:", ""),
            ("", "s.csv", ""),
        ] {
            let err = parse(text).unwrap_err().to_string();
            assert!(
                err.starts_with(starts) && err.contains(contains),
                "{text:?}: {err}"
            );
        }
    }
}
