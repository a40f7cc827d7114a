"""Where a model's depth is off: the median of exact / predicted depth on one sequence of a
synthetic world, on road and off-road pixels and by exact distance.

A single scale factor (the camera-height factor, or the median ratio over the image) cannot
tell a depth that is uniformly too small from one whose shape is wrong; this table can: a
metric model has 1.0 in every row, an up-to-scale one the same number in every row, and a
depth that grows too slowly with distance a ratio that grows with it.

    monoscale infer --run RUN --input WORLD/sequences/05 --out OUT --npy
    python tools/depth_ratio_by_distance.py --world WORLD --sequence 05 --infer OUT

Reads WORLD/depth/NN/*.png (16-bit, metres times world.toml's depth_png_scale),
WORLD/ground/NN/*.png (non-zero on the road) and OUT/npy/*.npy (float32 metres). Needs numpy
and Pillow.
"""

import argparse
import sys
import tomllib
from pathlib import Path

import numpy as np
from PIL import Image

BINS_M = [0.0, 5.0, 10.0, 20.0, 40.0, 80.0]
# Fewest pixels of a kind in a frame for its median to count.
MIN_PIXELS = 20


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", type=Path, required=True)
    parser.add_argument("--sequence", default="05")
    parser.add_argument("--infer", type=Path, required=True, help="a monoscale infer --npy output")
    parser.add_argument("--step", type=int, default=3, help="score every STEP-th frame")
    args = parser.parse_args()

    world_toml = args.world / "world.toml"
    try:
        world = tomllib.loads(world_toml.read_text())
        png_scale = float(world["depth_png_scale"])
    except (OSError, KeyError, ValueError, tomllib.TOMLDecodeError) as e:
        sys.exit(f"{world_toml}: not a monoscale synth world.toml with depth_png_scale ({e})")
    predictions = sorted((args.infer / "npy").glob("*.npy"))
    if not predictions:
        sys.exit(f"{args.infer / 'npy'}: no .npy depth maps (run monoscale infer with --npy)")

    kinds = ("road", "off-road")
    per_frame = {kind: [] for kind in kinds}
    per_bin = {(kind, b): [] for kind in kinds for b in range(len(BINS_M) - 1)}
    for path in predictions[:: max(args.step, 1)]:
        exact_path = args.world / "depth" / args.sequence / f"{path.stem}.png"
        ground_path = args.world / "ground" / args.sequence / f"{path.stem}.png"
        try:
            exact = np.asarray(Image.open(exact_path), dtype=np.float64) / png_scale
            ground = np.asarray(Image.open(ground_path)) > 0
        except OSError as e:
            sys.exit(f"frame {path.stem}: {e}")
        predicted = np.load(path).astype(np.float64)
        if predicted.shape != exact.shape:
            sys.exit(f"{path}: {predicted.shape} against the world's {exact.shape}")
        valid = (exact > 1e-3) & (exact < BINS_M[-1]) & (predicted > 1e-6)
        ratio = np.where(valid, exact / np.maximum(predicted, 1e-6), np.nan)
        for kind, mask in (("road", ground & valid), ("off-road", ~ground & valid)):
            if mask.sum() >= MIN_PIXELS:
                per_frame[kind].append(np.median(ratio[mask]))
            for b in range(len(BINS_M) - 1):
                in_bin = mask & (exact >= BINS_M[b]) & (exact < BINS_M[b + 1])
                if in_bin.sum() >= MIN_PIXELS:
                    per_bin[(kind, b)].append(np.median(ratio[in_bin]))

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


if __name__ == "__main__":
    main()
