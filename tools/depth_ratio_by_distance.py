"""Where a model's depth is off: the median of exact / predicted depth on one sequence of a
synthetic world, on road and off-road pixels and by exact distance.

A single scale factor (the camera-height factor, or the median ratio over the image) cannot
tell a depth that is uniformly too small from one whose shape is wrong; this table can: a
metric model has 1.0 in every row, an up-to-scale one the same number in every row, and a
depth that grows too slowly with distance a ratio that grows with it.

    monoscale infer --run RUN --input WORLD/sequences/05 --out OUT --npy
    python tools/depth_ratio_by_distance.py --world WORLD --sequence 05 --infer OUT

`--by-motion` adds the same ratio binned by how far each pixel's point moves in the image
between the frame and the next (pixels, from the exact depth, the exact poses and the
intrinsics): the photometric loss can only place points whose motion it can resolve, neither
a fraction of a pixel nor many pixels away from where a wrong depth puts them. `--by-row`
(with `--by-motion`) splits the pixels whose motion is well resolved (2 to 8 px) by image row,
in eighths of the height: a ratio that changes with the row at the same motion is a bias of the
nets (the row as a depth cue, or a tilted motion), not a lack of parallax.

`--picture FRAME PNG` draws one frame above its ratio map, divided by the frame's road median:
red where the model puts a point nearer than the road's scale says (up to 1.5x), green where
farther (down to 1/1.5), black where it agrees or there is no exact depth (the sky).

Reads WORLD/depth/NN/*.png (16-bit, metres times world.toml's depth_png_scale),
WORLD/ground/NN/*.png (non-zero on the road), OUT/npy/*.npy (float32 metres) and, for
`--by-motion`, WORLD/poses/NN.txt (KITTI's layout: T_world_cam, 12 numbers a line) and
world.toml's [intrinsics]. Needs numpy and Pillow.
"""

import argparse
import sys
import tomllib
from pathlib import Path

import numpy as np
from PIL import Image

from kitti_poses import read_poses

BINS_M = [0.0, 5.0, 10.0, 20.0, 40.0, 80.0]
MOTION_BINS_PX = [0.0, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, np.inf]
# Well-resolved motion for --by-row, pixels; and the number of row bands.
RESOLVED_MOTION_PX = (2.0, 8.0)
ROW_BANDS = 8
# Fewest pixels of a kind in a frame for its median to count.
MIN_PIXELS = 20


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", type=Path, required=True)
    parser.add_argument("--sequence", default="05")
    parser.add_argument("--infer", type=Path, required=True, help="a monoscale infer --npy output")
    parser.add_argument("--step", type=int, default=3, help="score every STEP-th frame")
    parser.add_argument("--by-motion", action="store_true",
                        help="also bin by each pixel's exact image motion to the next frame")
    parser.add_argument("--by-row", action="store_true",
                        help="with --by-motion: pixels moving 2-8 px, by image row")
    parser.add_argument("--picture", nargs=2, metavar=("FRAME", "PNG"),
                        help="draw frame FRAME (e.g. 000100) and its ratio map into PNG")
    args = parser.parse_args()
    if args.by_row and not args.by_motion:
        sys.exit("--by-row needs --by-motion")

    world_toml = args.world / "world.toml"
    try:
        world = tomllib.loads(world_toml.read_text())
        png_scale = float(world["depth_png_scale"])
    except (OSError, KeyError, ValueError, tomllib.TOMLDecodeError) as e:
        sys.exit(f"{world_toml}: not a monoscale synth world.toml with depth_png_scale ({e})")
    predictions = sorted((args.infer / "npy").glob("*.npy"))
    if not predictions:
        sys.exit(f"{args.infer / 'npy'}: no .npy depth maps (run monoscale infer with --npy)")

    poses = read_poses(args.world / "poses" / f"{args.sequence}.txt") if args.by_motion else None
    k = world.get("intrinsics") if args.by_motion else None
    if args.by_motion and not (k and all(key in k for key in ("fx", "fy", "cx", "cy"))):
        sys.exit(f"{world_toml}: no [intrinsics] with fx, fy, cx and cy (needed by --by-motion)")

    if args.picture:
        draw_ratio_picture(args, png_scale)

    kinds = ("road", "off-road")
    per_motion = {(kind, b): [] for kind in kinds for b in range(len(MOTION_BINS_PX) - 1)}
    per_row = {(kind, b): [] for kind in kinds for b in range(ROW_BANDS)}
    per_frame = {kind: [] for kind in kinds}
    per_bin = {(kind, b): [] for kind in kinds for b in range(len(BINS_M) - 1)}
    for path in predictions[:: max(args.step, 1)]:
        exact, ground, ratio, valid = read_frame(args, path.stem, png_scale)
        frame = int(path.stem)
        motion = (image_motion_px(exact, poses[frame], poses[frame + 1], k)
                  if poses is not None and frame + 1 < len(poses) else None)
        for kind, mask in (("road", ground & valid), ("off-road", ~ground & valid)):
            add_median(per_frame[kind], ratio, mask)
            for b in range(len(BINS_M) - 1):
                add_median(per_bin[(kind, b)], ratio,
                           mask & (exact >= BINS_M[b]) & (exact < BINS_M[b + 1]))
            if motion is None:
                continue
            for b in range(len(MOTION_BINS_PX) - 1):
                add_median(per_motion[(kind, b)], ratio,
                           mask & (motion >= MOTION_BINS_PX[b]) & (motion < MOTION_BINS_PX[b + 1]))
            resolved = mask & (motion >= RESOLVED_MOTION_PX[0]) & (motion < RESOLVED_MOTION_PX[1])
            for b in range(ROW_BANDS if args.by_row else 0):
                rows = np.zeros_like(resolved)
                rows[b * exact.shape[0] // ROW_BANDS:(b + 1) * exact.shape[0] // ROW_BANDS] = True
                add_median(per_row[(kind, b)], ratio, resolved & rows)

    def cell(values):
        return f"{np.median(values):.3f} ({len(values)})" if values else "—"

    print(f"median over frames of each frame's median exact / predicted depth "
          f"(frames counted), sequence {args.sequence}, {args.infer}")
    print("| exact depth | road | off-road |")
    print("|---|---|---|")
    print(f"| all | {cell(per_frame['road'])} | {cell(per_frame['off-road'])} |")
    for b in range(len(BINS_M) - 1):
        print(f"| {BINS_M[b]:.0f}–{BINS_M[b + 1]:.0f} m | {cell(per_bin[('road', b)])} "
              f"| {cell(per_bin[('off-road', b)])} |")
    if poses is not None:
        print()
        print("| exact image motion to the next frame | road | off-road |")
        print("|---|---|---|")
        for b in range(len(MOTION_BINS_PX) - 1):
            low, high = MOTION_BINS_PX[b], MOTION_BINS_PX[b + 1]
            label = f"{low:g}–{high:g} px" if np.isfinite(high) else f"≥ {low:g} px"
            print(f"| {label} | {cell(per_motion[('road', b)])} "
                  f"| {cell(per_motion[('off-road', b)])} |")
    if args.by_row:
        low, high = RESOLVED_MOTION_PX
        print()
        print(f"| image rows (pixels moving {low:g}–{high:g} px) | road | off-road |")
        print("|---|---|---|")
        for b in range(ROW_BANDS):
            print(f"| {b}/{ROW_BANDS}–{b + 1}/{ROW_BANDS} of the height | "
                  f"{cell(per_row[('road', b)])} | {cell(per_row[('off-road', b)])} |")


def read_frame(args, frame, png_scale):
    """Frame FRAME's exact depth (metres), road mask, exact / predicted ratio (NaN where not
    scored) and the mask of scored pixels (exact depth under the last bin's edge)."""
    try:
        exact = np.asarray(Image.open(args.world / "depth" / args.sequence / f"{frame}.png"),
                           dtype=np.float64) / png_scale
        ground = np.asarray(Image.open(args.world / "ground" / args.sequence / f"{frame}.png")) > 0
        predicted = np.load(args.infer / "npy" / f"{frame}.npy").astype(np.float64)
    except OSError as e:
        sys.exit(f"frame {frame}: {e}")
    if predicted.shape != exact.shape:
        sys.exit(f"frame {frame}: predicted {predicted.shape} against the world's {exact.shape}")
    valid = (exact > 1e-3) & (exact < BINS_M[-1]) & (predicted > 1e-6)
    ratio = np.where(valid, exact / np.maximum(predicted, 1e-6), np.nan)
    return exact, ground, ratio, valid


def add_median(values, ratio, selection):
    """Appends the median of `ratio` over `selection` to `values` when it has enough pixels."""
    if selection.sum() >= MIN_PIXELS:
        values.append(np.median(ratio[selection]))


def draw_ratio_picture(args, png_scale):
    """Writes frame args.picture[0]'s image above its exact / predicted map over the road's
    median (red: predicted too near, green: too far, both saturating at 1.5x), 3x enlarged."""
    frame, out = args.picture
    try:
        image = np.asarray(Image.open(args.world / "sequences" / args.sequence / "image_2"
                                      / f"{frame}.png").convert("RGB"))
    except OSError as e:
        sys.exit(f"--picture {frame}: {e}")
    _, ground, ratio, valid = read_frame(args, frame, png_scale)
    if (ground & valid).sum() < MIN_PIXELS:
        sys.exit(f"--picture {frame}: fewer than {MIN_PIXELS} road pixels to scale by")
    relative = np.where(valid, ratio / np.median(ratio[ground & valid]), 1.0)
    log_r = np.clip(np.log(relative) / np.log(1.5), -1.0, 1.0)
    colours = np.stack([np.clip(log_r, 0, 1), np.clip(-log_r, 0, 1), np.zeros_like(log_r)], -1)
    both = np.concatenate([image, (colours * 255).astype(np.uint8)], axis=0)
    h, w = both.shape[:2]
    Image.fromarray(both).resize((3 * w, 3 * h), Image.NEAREST).save(out)
    print(f"wrote {out}")


def image_motion_px(depth_m, t_world_cam, t_world_next, k):
    """How far each pixel's point (at its exact depth) moves in the image between a frame
    posed at t_world_cam and the next, posed at t_world_next; infinite where the point ends
    behind the next camera."""
    h, w = depth_m.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    points = np.stack([(u - k["cx"]) / k["fx"] * depth_m, (v - k["cy"]) / k["fy"] * depth_m,
                       depth_m, np.ones_like(depth_m)], axis=-1)
    next_from_cam = np.linalg.inv(t_world_next) @ t_world_cam
    moved = points @ next_from_cam.T
    z = moved[..., 2]
    ahead = z > 1e-3
    safe_z = np.where(ahead, z, 1.0)
    du = k["fx"] * moved[..., 0] / safe_z + k["cx"] - u
    dv = k["fy"] * moved[..., 1] / safe_z + k["cy"] - v
    return np.where(ahead, np.hypot(du, dv), np.inf)


if __name__ == "__main__":
    main()
