//! `monoscale experiment`: each of the paper's tables from the committed runs on a small
//! synthetic world, in its rows and columns, every number equal to what `monoscale eval run`
//! prints for the same run and sequence; outside trajectories as extra rows; bad input.

use serde_json::Value;

mod common;
use common::*;

/// The committed stage-1 run (with the stage-2 plane net) and stage-2 run, as labelled rows.
const RUNS: [(&str, &str); 2] = [("unscaled", "depth-pose"), ("plane-run", "plane")];

struct Setup {
    _dir: tempfile::TempDir,
    world: std::path::PathBuf,
    runs: Vec<String>,
    plane: String,
}

fn setup() -> Setup {
    let dir = tempfile::tempdir().unwrap();
    // Three sequences (00 train, 01 validation, 02 test) of 48 frames: 24 to 72 m of road
    // each, enough for 20 m odometry segments.
    let world = demo_size_world(dir.path(), 3, 48);
    let models = demo_models();
    let runs = RUNS
        .iter()
        .map(|(label, stage)| format!("{label}={}", models.join(stage).display()))
        .collect();
    let plane = models.join("plane").display().to_string();
    Setup {
        _dir: dir,
        world,
        runs,
        plane,
    }
}

/// `monoscale experiment NAME --data WORLD --run ... --plane PLANE EXTRA... --json`.
fn experiment(s: &Setup, name: &str, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["experiment", name, "--data", path_str(&s.world)];
    for run in &s.runs {
        args.extend(["--run", run.as_str()]);
    }
    args.extend(["--plane", s.plane.as_str()]);
    args.extend_from_slice(extra);
    args.push("--json");
    monoscale(&args)
}

/// `monoscale eval run` of the committed run `stage` on `sequence`.
fn evaluation(s: &Setup, stage: &str, sequence: &str) -> Value {
    let run = demo_models().join(stage);
    json_of(monoscale(&[
        "eval",
        "run",
        "--run",
        path_str(&run),
        "--plane",
        &s.plane,
        "--data",
        path_str(&s.world),
        "--sequence",
        sequence,
    ]))
}

fn at<'a>(v: &'a Value, path: &str) -> &'a Value {
    path.split('.').fold(v, |v, key| &v[key])
}

/// The table's rows by label, and its column names.
fn cells(table: &Value) -> (Vec<String>, Vec<(String, Vec<Value>)>) {
    let columns = table["columns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap().to_string())
        .collect();
    let rows = table["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["label"].as_str().unwrap().to_string(),
                r["values"].as_array().unwrap().clone(),
            )
        })
        .collect();
    (columns, rows)
}

/// Checks that row `label`, column `column` equals the evaluator's `expected` (both empty, or
/// both the same number).
fn assert_cell(table: &Value, label: &str, column: &str, expected: &Value) {
    let (columns, rows) = cells(table);
    let c = columns
        .iter()
        .position(|name| name == column)
        .unwrap_or_else(|| panic!("no column {column:?} in {columns:?}"));
    let row = &rows
        .iter()
        .find(|(l, _)| l == label)
        .unwrap_or_else(|| panic!("no row {label:?}"))
        .1;
    assert_eq!(&row[c], expected, "{label} / {column}");
}

#[test]
fn each_table_has_the_papers_shape_and_the_evaluators_numbers() {
    let s = setup();
    let evals: Vec<[Value; 2]> = RUNS
        .iter()
        .map(|(_, stage)| [evaluation(&s, stage, "1"), evaluation(&s, stage, "2")])
        .collect();

    // Table I: one mean and one std column per sequence, a row per run.
    let table = json_of(experiment(&s, "scale-factor", &["--sequences", "1,2"]));
    let (columns, rows) = cells(&table);
    assert_eq!(columns, ["01 s mean", "01 s std", "02 s mean", "02 s std"]);
    assert_eq!(rows.len(), 2);
    for ((label, _), e) in RUNS.iter().zip(&evals) {
        for (k, seq) in ["01", "02"].iter().enumerate() {
            assert_cell(&table, label, &format!("{seq} s mean"), &e[k]["scale_mean"]);
            assert_cell(&table, label, &format!("{seq} s std"), &e[k]["scale_std"]);
        }
    }

    // Tables II and V: a row per run on the test sequence (the default).
    for (name, extra_columns) in [("ablation", 0), ("retrain", 2)] {
        let table = json_of(experiment(&s, name, &[]));
        let (columns, rows) = cells(&table);
        assert_eq!(columns.len(), 5 + extra_columns, "{name}: {columns:?}");
        assert_eq!(
            rows.iter().map(|r| r.0.as_str()).collect::<Vec<_>>(),
            ["unscaled", "plane-run"]
        );
        for ((label, _), e) in RUNS.iter().zip(&evals) {
            let e = &e[1];
            assert_cell(&table, label, "s mean", &e["scale_mean"]);
            assert_cell(
                &table,
                label,
                "abs_rel (no scaling)",
                &e["depth_none"]["abs_rel"],
            );
            assert_cell(
                &table,
                label,
                "median(exact)/median(pred)",
                &e["gt_over_pred_median"],
            );
            assert_cell(
                &table,
                label,
                "abs_rel (median-scaled)",
                &e["depth_median"]["abs_rel"],
            );
            if extra_columns > 0 {
                assert_cell(
                    &table,
                    label,
                    "t_err (%)",
                    at(e, "odometry.unaligned.trans_err_pct"),
                );
            }
        }
    }

    // Table III: five scalings per run, seven metrics and the frame count.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("tables");
    let table = json_of(experiment(&s, "depth", &["--out", path_str(&out)]));
    let (columns, rows) = cells(&table);
    assert_eq!(
        columns,
        [
            "abs_rel",
            "sq_rel (m)",
            "rmse (m)",
            "rmse_log",
            "a1",
            "a2",
            "a3",
            "frames"
        ]
    );
    assert_eq!(rows.len(), 10);
    for ((label, _), e) in RUNS.iter().zip(&evals) {
        for (scaling, key) in [
            ("no scaling", "depth_none"),
            ("camera height", "depth_camera_height"),
            ("DNet", "depth_dnet"),
            ("RANSAC plane", "depth_ransac"),
            ("median", "depth_median"),
        ] {
            let row = format!("{label}, {scaling}");
            for (metric, column) in [("abs_rel", "abs_rel"), ("rmse", "rmse (m)"), ("a1", "a1")] {
                assert_cell(&table, &row, column, &e[1][key][metric]);
            }
            assert_cell(&table, &row, "frames", &e[1][key]["images"].as_f64().into());
        }
    }
    let csv = std::fs::read_to_string(out.join("depth.csv")).unwrap();
    assert!(csv.starts_with("label,abs_rel,sq_rel (m),"), "{csv}");
    assert_eq!(csv.lines().count(), 11);
    let md = std::fs::read_to_string(out.join("depth.md")).unwrap();
    assert!(md.contains("| unscaled, camera height |"), "{md}");
    let written: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("depth.json")).unwrap()).unwrap();
    assert_eq!(written, table);

    // Table IV: four rows per run with an egomotion net's numbers, per sequence; the stage-2
    // run has no egomotion net, so its rows are empty; an outside trajectory (the truth at
    // half scale) scores zero after the scale alignment.
    let poses = std::fs::read_to_string(s.world.join("poses/02.txt")).unwrap();
    let halved: String = poses
        .lines()
        .map(|line| {
            let v: Vec<f64> = line
                .split_whitespace()
                .map(|x| x.parse().unwrap())
                .collect();
            let v: Vec<String> = v
                .iter()
                .enumerate()
                .map(|(k, x)| if k % 4 == 3 { x * 0.5 } else { *x }.to_string())
                .collect();
            v.join(" ") + "\n"
        })
        .collect();
    let external = dir.path().join("half.txt");
    std::fs::write(&external, halved).unwrap();
    let trajectory = format!("half-truth=2:{}", external.display());
    let table = json_of(experiment(
        &s,
        "vo",
        &["--sequences", "1,2", "--trajectory", &trajectory],
    ));
    let (columns, rows) = cells(&table);
    assert_eq!(
        columns,
        [
            "01 t_err (%)",
            "01 r_err (°/100 m)",
            "02 t_err (%)",
            "02 r_err (°/100 m)"
        ]
    );
    assert_eq!(rows.len(), 9);
    for (suffix, key) in [
        ("", "unaligned"),
        (", GT orientation", "gt_orientation"),
        (", DNet-rescaled", "dnet_rescaled"),
        (", scale-aligned", "scale_aligned"),
    ] {
        for (k, seq) in ["01", "02"].iter().enumerate() {
            let report = &evals[0][k]["odometry"][key];
            let label = format!("unscaled{suffix}");
            assert!(report["trans_err_pct"].is_number(), "{label}: {report}");
            assert_cell(
                &table,
                &label,
                &format!("{seq} t_err (%)"),
                &report["trans_err_pct"],
            );
            assert_cell(
                &table,
                &label,
                &format!("{seq} r_err (°/100 m)"),
                &report["rot_err_deg_per_100m"],
            );
            assert_cell(
                &table,
                &format!("plane-run{suffix}"),
                &format!("{seq} t_err (%)"),
                &Value::Null,
            );
        }
    }
    let gt_orientation = &evals[0][1]["odometry"]["gt_orientation"]["rot_err_deg_per_100m"];
    assert!(gt_orientation.as_f64().unwrap() < 1e-6, "{gt_orientation}");
    let (_, rows) = cells(&table);
    let half = &rows
        .iter()
        .find(|r| r.0 == "half-truth, scale-aligned")
        .unwrap()
        .1;
    assert_eq!(half[0], Value::Null, "no trajectory was given for 01");
    assert!(half[2].as_f64().unwrap() < 1e-6, "{half:?}");
}

/// Copies the folder `from` into `to`, recursively.
fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let path = entry.unwrap().path();
        let target = to.join(path.file_name().unwrap());
        if path.is_dir() {
            copy_dir(&path, &target);
        } else {
            std::fs::copy(&path, &target).unwrap();
        }
    }
}

#[test]
fn a_kitti_odometry_root_gives_the_tables_its_poses_allow() {
    let s = setup();
    // The world's images, calibration, times and poses without world.toml, depth or road:
    // what a KITTI odometry download holds.
    let kitti = s.world.parent().unwrap().join("kitti");
    copy_dir(&s.world.join("sequences"), &kitti.join("sequences"));
    copy_dir(&s.world.join("poses"), &kitti.join("poses"));
    let kitti_s = Setup {
        _dir: tempfile::tempdir().unwrap(),
        world: kitti.clone(),
        runs: s.runs.clone(),
        plane: s.plane.clone(),
    };
    let err = failure_of(experiment(&kitti_s, "scale-factor", &[]));
    assert!(err.contains("give --sequences"), "{err}");
    let table = json_of(experiment(&kitti_s, "scale-factor", &["--sequences", "2"]));
    assert!(
        table["protocol"]
            .as_str()
            .unwrap()
            .starts_with("KITTI odometry")
    );
    let e = json_of(monoscale(&[
        "eval",
        "run",
        "--run",
        path_str(&demo_models().join("depth-pose")),
        "--plane",
        &s.plane,
        "--data",
        path_str(&kitti),
        "--sequence",
        "2",
    ]));
    assert!(e["scale_mean"].is_number(), "{e}");
    assert!(e["depth_none"].is_null() && e["plane_iou"].is_null(), "{e}");
    assert_cell(&table, "unscaled", "02 s mean", &e["scale_mean"]);
    // The same frames and nets give the same factor as on the synthetic world.
    let synthetic = evaluation(&s, "depth-pose", "2");
    assert_eq!(e["scale_mean"], synthetic["scale_mean"]);
    let table = json_of(experiment(&kitti_s, "depth", &["--sequences", "2"]));
    assert_cell(&table, "unscaled, no scaling", "abs_rel", &Value::Null);
}

#[test]
fn bad_requests_are_clear_errors() {
    let s = setup();
    let err = failure_of(experiment(&s, "depth", &["--sequences", "1,2"]));
    assert!(err.contains("scores one sequence"), "{err}");
    let err = failure_of(experiment(
        &s,
        "scale-factor",
        &["--trajectory", "x=2:y.txt"],
    ));
    assert!(err.contains("vo table"), "{err}");
    let err = failure_of(experiment(&s, "vo", &["--trajectory", "orb=7:none.txt"]));
    assert!(err.contains("none.txt"), "{err}");
    let err = expect_failure(&[
        "experiment",
        "ablation",
        "--data",
        path_str(&s.world),
        "--run",
        &s.runs[0],
        "--run",
        &s.runs[0],
        "--plane",
        &s.plane,
    ]);
    assert!(err.contains("two runs are labelled \"unscaled\""), "{err}");
    let missing = s.world.join("no-such-run");
    let err = expect_failure(&[
        "experiment",
        "depth",
        "--data",
        path_str(&s.world),
        "--run",
        path_str(&missing),
    ]);
    assert!(err.contains("no-such-run"), "{err}");
}
