//! Plots, each written as PNG and SVG (atomically): the top-down trajectory (x–z plane, equal
//! axes, estimate against ground truth), the segment errors per length, and the scale factor over
//! frames. Text uses DejaVu Sans embedded from the `dejavu` crate through plotters' `ab_glyph`
//! feature, so no system font library is needed.

use std::io::Cursor;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use monoscale_geom::{Pose, write_atomic};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::{EvalError, LengthError, MatchedTrajectories, OdometryEvaluation, ScaleFactorRow};

/// The family name the embedded font is registered under.
const FONT: &str = "sans-serif";
/// Pixels reserved for tick labels: below the x axis and left of the y axis.
const X_LABEL_AREA_PX: u32 = 45;
const Y_LABEL_AREA_PX: u32 = 70;
/// Extra room around the data, as a fraction of its extent.
const PAD_FRACTION: f64 = 0.05;

/// Registers the embedded font once; later calls return the first outcome.
fn ensure_font() -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular())
                .map_err(|_| "the embedded DejaVu Sans font could not be parsed".to_string())
        })
        .clone()
}

/// Something drawable on any plotters backend.
trait Figure {
    /// Canvas size in pixels (SVG user units).
    fn size(&self) -> (u32, u32);
    /// Draws onto a white canvas.
    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>;
}

/// Writes `figure` as `<dir>/<name>.png` and `<dir>/<name>.svg`; returns both paths.
fn save(figure: &impl Figure, dir: &Path, name: &str) -> Result<Vec<PathBuf>, EvalError> {
    std::fs::create_dir_all(dir).map_err(EvalError::io(dir))?;
    let (png, svg) = (
        dir.join(format!("{name}.png")),
        dir.join(format!("{name}.svg")),
    );
    let plot_err = |path: &Path| {
        let path = path.to_path_buf();
        move |message: String| EvalError::Plot { path, message }
    };
    ensure_font().map_err(plot_err(&png))?;
    let (w, h) = figure.size();
    let mut pixels = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
        render(figure, &root).map_err(plot_err(&png))?;
    }
    let image = image::RgbImage::from_raw(w, h, pixels)
        .ok_or_else(|| plot_err(&png)("pixel buffer size".to_string()))?;
    let mut bytes = Vec::new();
    image
        .write_to(&mut Cursor::new(&mut bytes), image::ImageFormat::Png)
        .map_err(|source| EvalError::Image {
            path: png.clone(),
            source,
        })?;
    write_atomic(&png, &bytes)?;
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, (w, h)).into_drawing_area();
        render(figure, &root).map_err(plot_err(&svg))?;
    }
    write_atomic(&svg, text.as_bytes())?;
    Ok(vec![png, svg])
}

fn render<DB: DrawingBackend>(
    figure: &impl Figure,
    root: &DrawingArea<DB, Shift>,
) -> Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    figure.draw(root).map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

/// The data range `[min, max]` of `values`, padded; a flat range is widened, an empty one is `0..1`.
fn padded_range(values: impl Iterator<Item = f64>) -> Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !(lo.is_finite() && hi.is_finite()) {
        return 0.0..1.0;
    }
    let pad = if hi > lo {
        (hi - lo) * PAD_FRACTION
    } else {
        PAD_FRACTION * lo.abs().max(1.0)
    };
    (lo - pad)..(hi + pad)
}

/// Axis ranges covering `x` and `y` with the same metres per pixel on a `width_px` x
/// `height_px` plotting area (equal axes), centred on the data.
pub fn equal_aspect_ranges(
    x: Range<f64>,
    y: Range<f64>,
    width_px: u32,
    height_px: u32,
) -> (Range<f64>, Range<f64>) {
    let (w, h) = (f64::from(width_px.max(1)), f64::from(height_px.max(1)));
    let per_px = ((x.end - x.start) / w).max((y.end - y.start) / h);
    let (cx, cy) = (0.5 * (x.start + x.end), 0.5 * (y.start + y.end));
    (
        (cx - 0.5 * per_px * w)..(cx + 0.5 * per_px * w),
        (cy - 0.5 * per_px * h)..(cy + 0.5 * per_px * h),
    )
}

/// A chart in metres (or frames) on both axes.
type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
/// What a plotters drawing call returns on the backend `DB`.
type DrawResult<T, DB> = Result<T, DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// `root` under the figure title `title`, with the figures' margins.
fn titled<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
) -> DrawResult<DrawingArea<DB, Shift>, DB> {
    Ok(root.titled(title, (FONT, 22))?.margin(5, 20, 5, 20))
}

/// A chart over `x` by `y` on `area`, with the tick-label areas and the axes described as
/// `x_desc` and `y_desc`.
fn chart<'a, DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (x, y): (Range<f64>, Range<f64>),
    (x_desc, y_desc): (&str, &str),
) -> DrawResult<Chart<'a, DB>, DB> {
    let mut chart = ChartBuilder::on(area)
        .x_label_area_size(X_LABEL_AREA_PX)
        .y_label_area_size(Y_LABEL_AREA_PX)
        .build_cartesian_2d(x, y)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((FONT, 14))
        .draw()?;
    Ok(chart)
}

/// Draws `points` as a line `width_px` wide and enters it in the legend as `label`.
fn labelled_line<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    points: &[(f64, f64)],
    colour: RGBAColor,
    width_px: u32,
    label: String,
) -> DrawResult<(), DB> {
    chart
        .draw_series(LineSeries::new(
            points.iter().copied(),
            colour.stroke_width(width_px),
        ))?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
    Ok(())
}

/// Draws the legend box at `position`.
fn legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    position: SeriesLabelPosition,
) -> DrawResult<(), DB> {
    chart
        .configure_series_labels()
        .position(position)
        .label_font((FONT, 14))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
}

/// Top-down trajectory: camera centres in the x–z plane of the first matched frame.
struct TrajectoryFigure {
    gt: Vec<(f64, f64)>,
    estimates: Vec<(String, Vec<(f64, f64)>)>,
}

impl Figure for TrajectoryFigure {
    fn size(&self) -> (u32, u32) {
        (900, 900)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let area = titled(root, "Trajectory, top-down (x-z)")?;
        let (aw, ah) = area.dim_in_pixel();
        let all = || {
            self.gt
                .iter()
                .chain(self.estimates.iter().flat_map(|(_, points)| points))
        };
        let ranges = equal_aspect_ranges(
            padded_range(all().map(|p| p.0)),
            padded_range(all().map(|p| p.1)),
            aw.saturating_sub(Y_LABEL_AREA_PX),
            ah.saturating_sub(X_LABEL_AREA_PX),
        );
        let mut chart = chart(&area, ranges, ("x (m)", "z (m)"))?;
        if !self.gt.is_empty() {
            labelled_line(
                &mut chart,
                &self.gt,
                BLACK.to_rgba(),
                2,
                "ground truth".into(),
            )?;
        }
        for (i, (label, points)) in self.estimates.iter().enumerate() {
            let colour = ESTIMATE_COLOURS[i % ESTIMATE_COLOURS.len()].to_rgba();
            labelled_line(&mut chart, points, colour, 2, label.clone())?;
        }
        // The first frame: the origin after re-basing.
        let start = self
            .gt
            .first()
            .or_else(|| self.estimates.first().and_then(|(_, p)| p.first()));
        chart
            .draw_series(start.map(|&p| Circle::new(p, 6, BLUE.filled())))?
            .label("start")
            .legend(|(x, y)| Circle::new((x + 10, y), 5, BLUE.filled()));
        legend(&mut chart, SeriesLabelPosition::UpperLeft)
    }
}

/// Translation and rotation error per segment length, side by side.
struct SegmentFigure {
    trans: Vec<(f64, f64)>,
    rot: Vec<(f64, f64)>,
}

impl Figure for SegmentFigure {
    fn size(&self) -> (u32, u32) {
        (1200, 500)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let root = root.titled("Segment errors per length", (FONT, 22))?;
        let panels = root.split_evenly((1, 2));
        let series = [
            (&self.trans, "translation error (%)", BLUE),
            (&self.rot, "rotation error (deg/100 m)", RED),
        ];
        for (panel, (points, y_desc, colour)) in panels.iter().zip(series) {
            let x = padded_range(points.iter().map(|p| p.0));
            let top = points.iter().map(|p| p.1).fold(0.0, f64::max).max(1e-9) * 1.1;
            let mut chart = chart(
                &panel.margin(10, 20, 10, 20),
                (x, 0.0..top),
                ("segment length (m)", y_desc),
            )?;
            chart.draw_series(LineSeries::new(
                points.iter().copied(),
                colour.stroke_width(2),
            ))?;
            chart.draw_series(points.iter().map(|&p| Circle::new(p, 4, colour.filled())))?;
        }
        Ok(())
    }
}

/// Scale factor over frames, one line per sequence.
struct ScaleFigure {
    sequences: Vec<(String, Vec<(f64, f64)>)>,
}

impl Figure for ScaleFigure {
    fn size(&self) -> (u32, u32) {
        (1200, 500)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let area = titled(root, "Scale factor over frames")?;
        let all = || self.sequences.iter().flat_map(|(_, p)| p.iter());
        let ranges = (
            padded_range(all().map(|p| p.0)),
            padded_range(all().map(|p| p.1)),
        );
        let mut chart = chart(&area, ranges, ("frame", "scale factor"))?;
        for (i, (name, points)) in self.sequences.iter().enumerate() {
            let colour = Palette99::pick(i).to_rgba();
            labelled_line(&mut chart, points, colour, 1, format!("sequence {name}"))?;
        }
        legend(&mut chart, SeriesLabelPosition::MiddleRight)
    }
}

/// Line colours of the estimates in a trajectory figure (ground truth is black).
const ESTIMATE_COLOURS: [RGBColor; 4] = [RED, BLUE, GREEN, MAGENTA];

/// Writes `trajectory.{png,svg}`: matched ground truth and aligned estimate, x–z, equal axes.
pub fn plot_trajectory(
    matched: &MatchedTrajectories,
    dir: &Path,
) -> Result<Vec<PathBuf>, EvalError> {
    plot_trajectories(&[("estimate", matched)], dir, "trajectory")
}

/// Writes `NAME.{png,svg}`: one trajectory with no ground truth (`T_world_cam` per frame),
/// top-down x–z, equal axes.
pub fn plot_path(
    label: &str,
    poses: &[Pose],
    dir: &Path,
    name: &str,
) -> Result<Vec<PathBuf>, EvalError> {
    let figure = TrajectoryFigure {
        gt: Vec::new(),
        estimates: vec![(
            label.to_string(),
            poses
                .iter()
                .map(|p| (p.translation.vector.x, p.translation.vector.z))
                .collect(),
        )],
    };
    save(&figure, dir, name)
}

/// Writes `NAME.{png,svg}`: several estimates of one drive against its ground truth, x–z,
/// equal axes; each `(label, matched)` is drawn as matched (align it first). The ground truth
/// is the first estimate's matched frames.
pub fn plot_trajectories(
    estimates: &[(&str, &MatchedTrajectories)],
    dir: &Path,
    name: &str,
) -> Result<Vec<PathBuf>, EvalError> {
    let xz = |p: &monoscale_geom::Pose| (p.translation.vector.x, p.translation.vector.z);
    let first = estimates
        .first()
        .ok_or_else(|| EvalError::Invalid("a trajectory plot needs an estimate".into()))?
        .1;
    let figure = TrajectoryFigure {
        gt: (0..first.est.len()).map(|k| xz(first.gt_of(k))).collect(),
        estimates: estimates
            .iter()
            .map(|(label, m)| (label.to_string(), m.est.iter().map(xz).collect()))
            .collect(),
    };
    save(&figure, dir, name)
}

/// Writes `segment_errors.{png,svg}` from the per-length breakdown (lengths without segments
/// are left out).
pub fn plot_segment_errors(
    per_length: &[LengthError],
    dir: &Path,
) -> Result<Vec<PathBuf>, EvalError> {
    let figure = SegmentFigure {
        trans: per_length
            .iter()
            .filter_map(|l| Some((l.length_m, l.trans_err_pct?)))
            .collect(),
        rot: per_length
            .iter()
            .filter_map(|l| Some((l.length_m, l.rot_err_deg_per_100m?)))
            .collect(),
    };
    save(&figure, dir, "segment_errors")
}

/// Both odometry plots; returns the files written.
pub fn plot_odometry(
    evaluation: &OdometryEvaluation,
    dir: &Path,
) -> Result<Vec<PathBuf>, EvalError> {
    let mut files = plot_trajectory(&evaluation.matched, dir)?;
    files.extend(plot_segment_errors(&evaluation.report.per_length, dir)?);
    Ok(files)
}

/// Writes `scale_factor.{png,svg}`: the factor over frames, one line per sequence.
pub fn plot_scale_factors(rows: &[ScaleFactorRow], dir: &Path) -> Result<Vec<PathBuf>, EvalError> {
    let mut sequences: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for r in rows {
        let point = (r.frame as f64, r.scale_factor);
        match sequences.iter_mut().find(|(name, _)| *name == r.sequence) {
            Some((_, points)) => points.push(point),
            None => sequences.push((r.sequence.clone(), vec![point])),
        }
    }
    save(&ScaleFigure { sequences }, dir, "scale_factor")
}

/// One panel of [`plot_curves`]: named lines over a shared x axis.
#[derive(Debug, Clone, PartialEq)]
pub struct CurvePanel {
    /// The panel's y-axis label.
    pub y_desc: String,
    /// `(label, points)` per line.
    pub lines: Vec<(String, Vec<(f64, f64)>)>,
}

struct CurvesFigure {
    title: String,
    x_desc: String,
    panels: Vec<CurvePanel>,
}

impl CurvesFigure {
    /// `(rows, columns)` of panels: two per row, one column for a single panel.
    fn grid(&self) -> (usize, usize) {
        let columns = self.panels.len().clamp(1, 2);
        (self.panels.len().div_ceil(columns).max(1), columns)
    }
}

const LINE_COLOURS: [RGBColor; 6] = [BLUE, RED, GREEN, MAGENTA, CYAN, BLACK];

impl Figure for CurvesFigure {
    fn size(&self) -> (u32, u32) {
        let (rows, columns) = self.grid();
        (600 * columns as u32, 60 + 320 * rows as u32)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let root = root.titled(&self.title, (FONT, 22))?;
        let cells = root.split_evenly(self.grid());
        for (cell, panel) in cells.iter().zip(&self.panels) {
            let all = || panel.lines.iter().flat_map(|(_, p)| p.iter());
            let ranges = (
                padded_range(all().map(|p| p.0)),
                padded_range(all().map(|p| p.1)),
            );
            let mut chart = chart(
                &cell.margin(10, 10, 10, 20),
                ranges,
                (&self.x_desc, &panel.y_desc),
            )?;
            for (i, (label, points)) in panel.lines.iter().enumerate() {
                let colour = LINE_COLOURS[i % LINE_COLOURS.len()].to_rgba();
                labelled_line(&mut chart, points, colour, 1, label.clone())?;
            }
            if panel.lines.len() > 1 {
                legend(&mut chart, SeriesLabelPosition::UpperRight)?;
            }
        }
        Ok(())
    }
}

/// Writes `NAME.{png,svg}`: panels of line plots (two per row) over one x axis, for curves
/// such as training losses and the scale factor over iterations.
pub fn plot_curves(
    title: &str,
    x_desc: &str,
    panels: Vec<CurvePanel>,
    dir: &Path,
    name: &str,
) -> Result<Vec<PathBuf>, EvalError> {
    let figure = CurvesFigure {
        title: title.to_string(),
        x_desc: x_desc.to_string(),
        panels,
    };
    save(&figure, dir, name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use monoscale_geom::Pose;
    use monoscale_geom::nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn equal_aspect_gives_the_same_metres_per_pixel() {
        let (x, y) = equal_aspect_ranges(0.0..100.0, -10.0..10.0, 800, 400);
        let per_px_x = (x.end - x.start) / 800.0;
        let per_px_y = (y.end - y.start) / 400.0;
        assert!((per_px_x - per_px_y).abs() < 1e-12 && (per_px_x - 0.125).abs() < 1e-12);
        assert!((0.5 * (y.start + y.end)).abs() < 1e-12);
    }

    /// A PNG of the figure's size that is not blank, and an SVG holding the legend text.
    fn check_outputs(files: &[PathBuf], size: (u32, u32), svg_text: &str) {
        let png = image::open(&files[0]).unwrap().to_rgb8();
        assert_eq!(png.dimensions(), size);
        let dark = png
            .pixels()
            .filter(|p| p.0.iter().all(|&c| c < 100))
            .count();
        assert!(dark > 1000, "{dark} dark pixels");
        let svg = std::fs::read_to_string(&files[1]).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.contains(svg_text),
            "{}",
            &svg[..200.min(svg.len())]
        );
    }

    #[test]
    fn odometry_and_scale_plots_are_written() {
        let dir = tempfile::tempdir().unwrap();
        let poses: Vec<Pose> = (0..200)
            .map(|i| {
                let t = i as f64 * 0.05;
                Pose::from_parts(
                    Translation3::new(30.0 * t.sin(), 0.0, 30.0 * (1.0 - t.cos())),
                    UnitQuaternion::identity(),
                )
            })
            .collect();
        let matched = MatchedTrajectories {
            est: poses.clone(),
            gt: poses,
            frames: (0..200).collect(),
        };
        check_outputs(
            &plot_trajectory(&matched, dir.path()).unwrap(),
            (900, 900),
            "ground truth",
        );
        let per_length = vec![
            LengthError {
                length_m: 100.0,
                trans_err_pct: Some(2.0),
                rot_err_deg_per_100m: Some(0.3),
                segments: 5,
            },
            LengthError {
                length_m: 200.0,
                trans_err_pct: Some(1.5),
                rot_err_deg_per_100m: Some(0.2),
                segments: 3,
            },
            LengthError {
                length_m: 300.0,
                trans_err_pct: None,
                rot_err_deg_per_100m: None,
                segments: 0,
            },
        ];
        check_outputs(
            &plot_segment_errors(&per_length, dir.path()).unwrap(),
            (1200, 500),
            "segment length",
        );
        let rows: Vec<ScaleFactorRow> = (0..50)
            .map(|f| ScaleFactorRow {
                sequence: "09".into(),
                frame: f,
                scale_factor: 1.0 + 0.01 * f as f64,
            })
            .collect();
        check_outputs(
            &plot_scale_factors(&rows, dir.path()).unwrap(),
            (1200, 500),
            "sequence 09",
        );
        assert!(!dir.path().join("trajectory.png.tmp").exists());
    }

    /// A single panel fills the figure's width; more go two to a row.
    #[test]
    fn curve_panels_fill_their_rows() {
        let dir = tempfile::tempdir().unwrap();
        let panel = |name: &str| CurvePanel {
            y_desc: name.into(),
            lines: vec![
                (
                    "train".into(),
                    (0..50).map(|i| (i as f64, (i as f64).sqrt())).collect(),
                ),
                ("validation".into(), vec![(10.0, 3.0), (40.0, 6.0)]),
            ],
        };
        let one = plot_curves("One", "iteration", vec![panel("s")], dir.path(), "one").unwrap();
        check_outputs(&one, (600, 380), "validation");
        let three = vec![panel("a"), panel("b"), panel("c")];
        let three = plot_curves("Three", "iteration", three, dir.path(), "three").unwrap();
        check_outputs(&three, (1200, 700), "train");
    }
}
