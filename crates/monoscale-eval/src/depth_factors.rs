//! Per-image scale factors for depth evaluation (`DepthScaling::Given`): a CSV with the header
//! `image,scale_factor`, `image` being the file stem of a ground-truth depth map (`000042` for
//! `000042.png`) and `scale_factor` the positive number its prediction is multiplied by, for
//! example the camera-height factor `s = h_known / ĥ` of the plane fit (docs/architecture.md,
//! "Evaluation protocols").

use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::EvalError;
use crate::csv_rows::{ScaleFactorRecord, parse_rows};

/// The header the CSV must start with, in this order.
const HEADER: [&str; 2] = ["image", "scale_factor"];

/// One row of the per-image scale-factor CSV.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct ImageScaleFactor {
    /// The file stem of the ground-truth depth map.
    pub image: String,
    /// The factor its prediction is multiplied by.
    pub scale_factor: f64,
    /// The 1-based line of the CSV it came from.
    #[serde(skip)]
    pub line: usize,
}

impl ScaleFactorRecord for ImageScaleFactor {
    fn scale_factor(&self) -> f64 {
        self.scale_factor
    }
}

/// Reads a per-image scale-factor CSV; see [`parse_image_scale_factors`].
pub fn read_image_scale_factors(path: &Path) -> Result<Vec<ImageScaleFactor>, EvalError> {
    let file = std::fs::File::open(path).map_err(EvalError::io(path))?;
    parse_image_scale_factors(file, path)
}

/// Parses the CSV (header `image,scale_factor`); every error names `path` and the line, and an
/// image named twice is an error at its second line.
pub fn parse_image_scale_factors(
    reader: impl Read,
    path: &Path,
) -> Result<Vec<ImageScaleFactor>, EvalError> {
    let rows = parse_rows::<ImageScaleFactor>(reader, path, &HEADER)?;
    let mut first_line: HashMap<String, usize> = HashMap::new();
    let mut out = Vec::with_capacity(rows.len());
    for (line, mut row) in rows {
        if let Some(first) = first_line.insert(row.image.clone(), line) {
            return Err(EvalError::Csv {
                path: path.to_path_buf(),
                line,
                message: format!("image `{}` already has a factor on line {first}", row.image),
            });
        }
        row.line = line;
        out.push(row);
    }
    Ok(out)
}

/// The factor of every (ground truth, prediction) pair, in pair order, looked up by the stem of
/// the ground-truth file. A pair without a factor, or a factor for an image not among the pairs,
/// is an error naming `csv_path` (and the line of the unused row).
pub fn factors_for_pairs(
    factors: &[ImageScaleFactor],
    pairs: &[(PathBuf, PathBuf)],
    csv_path: &Path,
) -> Result<Vec<f64>, EvalError> {
    let by_image: HashMap<&str, &ImageScaleFactor> =
        factors.iter().map(|f| (f.image.as_str(), f)).collect();
    let stem = |gt: &Path| gt.file_stem().map(|s| s.to_string_lossy().into_owned());
    let ordered = pairs
        .iter()
        .map(|(gt, _)| {
            stem(gt)
                .and_then(|s| by_image.get(s.as_str()).map(|f| f.scale_factor))
                .ok_or_else(|| {
                    EvalError::Invalid(format!(
                        "{}: no scale factor for image `{}` (ground truth {}); the `image` column \
                         holds file stems",
                        csv_path.display(),
                        stem(gt).unwrap_or_default(),
                        gt.display()
                    ))
                })
        })
        .collect::<Result<Vec<f64>, EvalError>>()?;
    let stems: Vec<Option<String>> = pairs.iter().map(|(gt, _)| stem(gt)).collect();
    if let Some(unused) = factors
        .iter()
        .find(|f| !stems.iter().any(|s| s.as_deref() == Some(f.image.as_str())))
    {
        return Err(EvalError::Csv {
            path: csv_path.to_path_buf(),
            line: unused.line,
            message: format!(
                "image `{}` has no ground-truth depth map among the {} evaluated",
                unused.image,
                pairs.len()
            ),
        });
    }
    Ok(ordered)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Vec<ImageScaleFactor>, EvalError> {
        parse_image_scale_factors(text.as_bytes(), Path::new("f.csv"))
    }

    fn pairs(stems: &[&str]) -> Vec<(PathBuf, PathBuf)> {
        stems
            .iter()
            .map(|s| {
                (
                    PathBuf::from(format!("gt/{s}.png")),
                    PathBuf::from(format!("pred/{s}.npy")),
                )
            })
            .collect()
    }

    #[test]
    fn factors_follow_the_pair_order_not_the_file_order() {
        let rows = parse("image,scale_factor\n000002,3.5\n000000, 1.25\n000001,2\n").unwrap();
        assert_eq!(rows[1].line, 3);
        let ordered = factors_for_pairs(
            &rows,
            &pairs(&["000000", "000001", "000002"]),
            Path::new("f.csv"),
        )
        .unwrap();
        assert_eq!(ordered, vec![1.25, 2.0, 3.5]);
    }

    #[test]
    fn missing_unused_duplicate_and_bad_factors_are_named() {
        let rows = parse("image,scale_factor\na,1\nb,2\n").unwrap();
        let err = factors_for_pairs(&rows, &pairs(&["a", "c"]), Path::new("f.csv"))
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("f.csv:") && err.contains("`c`") && err.contains("gt/c.png"),
            "{err}"
        );
        let err = factors_for_pairs(&rows, &pairs(&["a"]), Path::new("f.csv"))
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("f.csv:3:") && err.contains("`b`"), "{err}");
        // (text, the error's start, a part of the message)
        for (text, starts, contains) in [
            ("image,scale_factor\na,1\na,2\n", "f.csv:3:", "line 2"),
            ("image,scale_factor\na,0\n", "f.csv:2:", "positive"),
            ("image,factor\na,1\n", "f.csv:1:", "image,scale_factor"),
            ("image,scale_factor\n", "f.csv:1:", "empty"),
        ] {
            let err = parse(text).unwrap_err().to_string();
            assert!(
                err.starts_with(starts) && err.contains(contains),
                "{text:?}: {err}"
            );
        }
    }
}
