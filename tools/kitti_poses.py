"""KITTI pose files for the tools: one T_world_cam a line, as 12 numbers (the 3x4 matrix by
rows) or 13 (a leading frame index, as `monoscale demo` writes its trajectories)."""

import sys

import numpy as np


def read_poses(path):
    """The 4x4 T_world_cam of each line of `path`; exits naming the file on bad input."""
    try:
        rows = np.loadtxt(path, ndmin=2)
    except (OSError, ValueError) as e:
        sys.exit(f"{path}: {e}")
    if rows.shape[1] == 13:
        rows = rows[:, 1:]
    if rows.shape[1] != 12:
        sys.exit(f"{path}: {rows.shape[1]} numbers a line, expected 12 (KITTI's 3x4 poses) "
                 "or 13 (with a leading frame index)")
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    poses[:, :3, :] = rows.reshape(-1, 3, 4)
    return poses
