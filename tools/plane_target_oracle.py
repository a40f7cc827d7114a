"""What stage 2's targets can tell apart on one sequence of a synthetic world: the road from
the raised sidewalks, by the stage-1 depth alone.

Stage 2 fits a reference plane to the frozen depth inside the lower-centre training region and
trains the mask toward the pixels near it. Here `q = n . p / h` is each pixel's point against
that plane (1: on it; a sidewalk 0.15 m above a road seen from 1.65 m reads 0.91 with exact
depth). The script prints, for the predicted and for the exact depth:

- the IoU with the exact road of the band `|q - 1| < b` (what the paper's loss aims at);
- the IoU of an oracle that knows the road: per image row, the road's own 5th-95th percentile
  range of `q` (no rule on `q` alone does better row by row);
- per band of image rows, the median and the 10th-90th percentiles of `q` on the road and on
  the sidewalks (pixels whose exact `q` is within 0.03 of the sidewalk's height), and the
  share of each inside a row-relative band `|q / q90(row) - 1| < 0.05`, where `q90` is the
  row's 90th percentile of `q` over pixels below the horizon (the road is the farthest surface
  along a downward ray);
- what the plane net's mask (OUT/mask, `> 0.5`) gets wrong: per band of rows its precision and
  recall against the exact road, and where its false positives lie (sidewalks, other surfaces
  near the road's height, the rest).

    monoscale infer --run RUN --input WORLD/sequences/04 --out OUT --npy
    python tools/plane_target_oracle.py --world WORLD --sequence 04 --infer OUT

Reads WORLD/world.toml ([intrinsics], depth_png_scale), WORLD/depth/NN/*.png,
WORLD/ground/NN/*.png, OUT/npy/*.npy and OUT/mask/*.png. Needs numpy and Pillow.
"""

import argparse
import tomllib
from pathlib import Path

import numpy as np
from PIL import Image

BANDS = [0.05, 0.1, 0.2]
# The image's lower half in six bands of rows (rows 48-55 .. 88-95 at the demo's height of 96).
ROW_BAND_COUNT = 6
ROW_RELATIVE_BAND = 0.05
SIDEWALK_Q = 0.91
SIDEWALK_TOLERANCE = 0.03
# Pixels with q above this are below the horizon (the row reference is taken over them).
BELOW_HORIZON_Q = 0.2
# Depth given to the sky (exact depth 0) so that its q is far from the plane.
SKY_DEPTH_M = 1e3
# infer writes the mask as 8-bit grey, 255 for 1; this byte is the first above 0.5.
MASK_BYTE_ABOVE_HALF = 128
# A false positive whose exact q is above this (and not a sidewalk) is near the road's height:
# kerbs and the bottoms of cars.
NEAR_ROAD_Q = 0.7


def reference_q(depth, fx, fy, cx, cy):
    """q = n . p / h against the plane fitted (total least squares) to the training region."""
    height, width = depth.shape
    v, u = np.mgrid[0:height, 0:width]
    points = np.stack([(u - cx) / fx * depth, (v - cy) / fy * depth, depth], -1)
    region = np.zeros((height, width), bool)
    region[6 * height // 7:, int(0.45 * width):int(0.55 * width)] = True
    inside = points[region]
    centre = inside.mean(0)
    normal = np.linalg.svd(inside - centre)[2][2]
    if normal[1] < 0:
        normal = -normal
    return (points @ normal) / (normal @ centre)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", type=Path, required=True)
    parser.add_argument("--sequence", default="04")
    parser.add_argument("--infer", type=Path, required=True, help="a monoscale infer --npy output")
    parser.add_argument("--step", type=int, default=10, help="score every STEP-th frame")
    args = parser.parse_args()
    world = tomllib.loads((args.world / "world.toml").read_text())
    k = world["intrinsics"]
    png_scale = world.get("depth_png_scale", 256.0)
    files = sorted((args.infer / "npy").glob("*.npy"))[:: args.step]
    if not files:
        raise SystemExit(f"{args.infer / 'npy'}: no .npy depth maps (run infer with --npy)")
    missing = [path.stem for path in files if not (args.infer / "mask" / f"{path.stem}.png").is_file()]
    if missing:
        raise SystemExit(f"{args.infer / 'mask'}: no mask for frames {', '.join(missing[:5])} "
                         "(an infer output of a run with a plane net holds one per frame)")
    height = np.load(files[0]).shape[0]
    row_bands = [(round(height * (1 + i / ROW_BAND_COUNT) / 2),
                  round(height * (1 + (i + 1) / ROW_BAND_COUNT) / 2)) for i in range(ROW_BAND_COUNT)]
    iou = {}
    rows = {}
    mask_rows = {}
    for path in files:
        road = np.array(Image.open(args.world / "ground" / args.sequence / f"{path.stem}.png")) > 0
        exact = np.array(Image.open(args.world / "depth" / args.sequence / f"{path.stem}.png"))
        exact = exact.astype(np.float64) / png_scale
        exact_q = reference_q(np.where(exact > 0, exact, SKY_DEPTH_M), k["fx"], k["fy"], k["cx"], k["cy"])
        sidewalk = ~road & (np.abs(exact_q - SIDEWALK_Q) < SIDEWALK_TOLERANCE)
        predicted_q = reference_q(np.load(path).astype(np.float64), k["fx"], k["fy"], k["cx"], k["cy"])
        mask = np.array(Image.open(args.infer / "mask" / f"{path.stem}.png")) >= MASK_BYTE_ABOVE_HALF
        false_positive = mask & ~road
        near_road = false_positive & ~sidewalk & (exact_q > NEAR_ROAD_Q) & (exact > 0)
        for band in [*row_bands, (0, None)]:
            r = slice(*band)
            tally = mask_rows.setdefault(band, np.zeros(7, np.int64))
            tally += [(mask & road)[r].sum(), false_positive[r].sum(), (~mask & road)[r].sum(),
                      (false_positive & sidewalk)[r].sum(), near_road[r].sum(), road[r].sum(),
                      sidewalk[r].sum()]
        for name, q in [("predicted", predicted_q), ("exact", exact_q)]:
            picks = {f"|q - 1| < {b}": np.abs(q - 1) < b for b in BANDS}
            oracle = np.zeros_like(road)
            for r in range(q.shape[0]):
                if road[r].sum() >= 3:
                    low, high = np.percentile(q[r][road[r]], [5, 95])
                    oracle[r] = (q[r] >= low) & (q[r] <= high)
            picks["oracle: the road's 5-95 % range per row"] = oracle
            for label, pick in picks.items():
                tally = iou.setdefault((name, label), [0, 0])
                tally[0] += (pick & road).sum()
                tally[1] += (pick | road).sum()
        q = predicted_q
        q90 = np.array([np.percentile(row[row > BELOW_HORIZON_Q], 90)
                        if (row > BELOW_HORIZON_Q).sum() >= 10 else np.nan for row in q])
        in_band = np.abs(q / q90[:, None] - 1) < ROW_RELATIVE_BAND
        for band in row_bands:
            rows_of = slice(*band)
            for kind, pixels in [("road", road), ("sidewalk", sidewalk)]:
                entry = rows.setdefault((band, kind), ([], [0, 0]))
                entry[0].append(q[rows_of][pixels[rows_of]])
                entry[1][0] += in_band[rows_of][pixels[rows_of]].sum()
                entry[1][1] += pixels[rows_of].sum()
    print(f"{len(files)} frames of sequence {args.sequence}\n")
    print("| depth | mask rule | IoU with the exact road |\n|---|---|---|")
    for (name, label), (inter, union) in iou.items():
        print(f"| {name} | {label} | {inter / max(union, 1):.3f} |")
    print("\n| rows | road: q p10 / p50 / p90 | sidewalk: q p10 / p50 / p90 "
          f"| inside |q/q90 - 1| < {ROW_RELATIVE_BAND}: road / sidewalk |\n|---|---|---|---|")
    for band in row_bands:
        cells = []
        shares = []
        for kind in ["road", "sidewalk"]:
            values, (inside, total) = rows[(band, kind)]
            values = np.concatenate(values)
            cells.append(" / ".join(f"{x:.3f}" for x in np.percentile(values, [10, 50, 90]))
                         if values.size else "none")
            shares.append(f"{inside / max(total, 1):.2f}")
        print(f"| {band[0]}-{band[1] - 1} | {cells[0]} | {cells[1]} | {' / '.join(shares)} |")
    print("\n| rows | road pixels | mask precision | mask recall | sidewalk in the mask "
          "| false positives: sidewalk / near the road's height / other |\n|---|---|---|---|---|---|")
    for band, (tp, fp, fn, side, near, road_px, side_px) in mask_rows.items():
        label = "all" if band[1] is None else f"{band[0]}-{band[1] - 1}"
        print(f"| {label} | {road_px} | {tp / max(tp + fp, 1):.3f} | {tp / max(tp + fn, 1):.3f} "
              f"| {side / max(side_px, 1):.2f} | {side} / {near} / {fp - side - near} |")
    tp, fp, fn, side = mask_rows[(0, None)][:4]
    print(f"\nmask IoU {tp / max(tp + fp + fn, 1):.3f}; with no sidewalk in it "
          f"{tp / max(tp + fp - side + fn, 1):.3f}")


if __name__ == "__main__":
    main()
