"""Where a model's egomotion is off: its frame-to-frame motions against the exact ones, axis by
axis.

The KITTI segment errors of `monoscale eval` add every error up along the path; this table
splits one step's error into its parts, which the depth has to absorb in training where the
pose is wrong: the rotation about each camera axis (pitch about x, yaw about y, roll about z;
degrees per frame), how much of the true yaw the model predicts (the least-squares gain and
offset of predicted on true yaw: 1 and 0 for a model that turns as the camera does), and the
direction of the translation (its lateral and vertical angle to the true one; the length is
left out, since an up-to-scale model's is arbitrary).

    monoscale infer --run RUN --input WORLD/sequences/05 --out OUT
    python tools/pose_error_by_axis.py --truth WORLD/poses/05.txt --predicted OUT/trajectory_kitti.txt

Both files in KITTI's layout (tools/kitti_poses.py): T_world_cam per frame, 12 numbers a line,
or 13 with a leading frame index. Needs numpy.
"""

import argparse
import sys

import numpy as np

from kitti_poses import read_poses


def steps(poses):
    """Frame-to-frame motions T_i^-1 T_{i+1}: rotation vectors (degrees) and translations."""
    rotations, translations = [], []
    for a, b in zip(poses, poses[1:]):
        step = np.linalg.inv(a) @ b
        r = step[:3, :3]
        # The rotation vector from the skew-symmetric part of the rotation matrix.
        skew = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / 2.0
        norm = np.linalg.norm(skew)  # sin of the angle: exact below 90 degrees a step
        angle = np.arcsin(np.clip(norm, 0.0, 1.0))
        rotations.append(skew * (angle / norm) if norm > 1e-12 else skew)
        translations.append(step[:3, 3])
    return np.degrees(np.array(rotations)), np.array(translations)


def heading_deg(t, axis):
    """The angle of each translation to the optical axis in the x-z (axis 0) or y-z (axis 1)
    plane, degrees."""
    return np.degrees(np.arctan2(t[:, axis], t[:, 2]))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--truth", required=True, help="the exact trajectory (KITTI layout)")
    parser.add_argument("--predicted", required=True, help="the model's trajectory (KITTI layout)")
    args = parser.parse_args()

    truth, predicted = read_poses(args.truth), read_poses(args.predicted)
    if len(truth) != len(predicted) or len(truth) < 3:
        sys.exit(f"{args.truth} has {len(truth)} poses and {args.predicted} {len(predicted)}: "
                 "expected the same number, at least 3")
    true_rot, true_t = steps(truth)
    pred_rot, pred_t = steps(predicted)
    moving = (np.linalg.norm(true_t, axis=1) > 1e-6) & (np.linalg.norm(pred_t, axis=1) > 1e-9)
    if moving.sum() < 2:
        sys.exit("fewer than 2 steps in which both trajectories move: no translation direction to compare")

    print(f"{len(true_rot)} steps; rotation in degrees per frame")
    print("| axis | true: mean / std | error: mean / RMS |")
    print("|---|---|---|")
    for i, axis in enumerate(["pitch (x)", "yaw (y)", "roll (z)"]):
        error = pred_rot[:, i] - true_rot[:, i]
        print(f"| {axis} | {true_rot[:, i].mean():.3f} / {true_rot[:, i].std():.3f} | "
              f"{error.mean():.3f} / {np.sqrt((error ** 2).mean()):.3f} |")
    yaw, yaw_pred = true_rot[:, 1], pred_rot[:, 1]
    if yaw.std() > 1e-9:
        design = np.vstack([yaw, np.ones_like(yaw)]).T
        (gain, offset), *_ = np.linalg.lstsq(design, yaw_pred, rcond=None)
        residual = yaw_pred - (gain * yaw + offset)
        print(f"\npredicted yaw = {gain:.3f} x true yaw {offset:+.3f} deg (residual std {residual.std():.3f} deg)")
    else:
        print("\nthe true yaw does not change: no yaw gain to fit")
    for axis, name in [(0, "lateral"), (1, "vertical")]:
        error = heading_deg(pred_t[moving], axis) - heading_deg(true_t[moving], axis)
        print(f"translation direction, {name}: error mean {error.mean():+.2f} deg, std {error.std():.2f} deg")


if __name__ == "__main__":
    main()
