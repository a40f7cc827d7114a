//! The reference check: the published example_0 result scored with the `kitti` protocol and
//! 7-DoF alignment reproduces the public evaluator's numbers to the printed precision
//! (seq 09: 2.884 %, 0.249 deg/100 m, ATE 8.387 m; seq 10: 3.298 %, 0.305 deg/100 m, 6.630 m).

use std::path::PathBuf;

use monoscale_eval::{Alignment, OdometryOptions, Protocol, evaluate_odometry_files};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn check(seq: &str, trans_pct: &str, rot: &str, ate: &str) {
    let options = OdometryOptions {
        protocol: Protocol::Kitti,
        alignment: Alignment::Sim3,
        ..OdometryOptions::default()
    };
    let eval = evaluate_odometry_files(
        &fixture(&format!("gt_{seq}.txt")),
        &fixture(&format!("example_0_{seq}.txt")),
        None,
        &options,
    )
    .unwrap();
    let r = &eval.report;
    println!("seq {seq}: {r:?}");
    assert_eq!(
        format!("{:.3}", r.trans_err_pct.unwrap()),
        trans_pct,
        "seq {seq} translation"
    );
    assert_eq!(
        format!("{:.3}", r.rot_err_deg_per_100m.unwrap()),
        rot,
        "seq {seq} rotation"
    );
    assert_eq!(format!("{:.3}", r.ate_m), ate, "seq {seq} ATE");
}

#[test]
fn example_0_sequence_09() {
    check("09", "2.884", "0.249", "8.387");
}

#[test]
fn example_0_sequence_10() {
    check("10", "3.298", "0.305", "6.630");
}
