"""How the plane fit that gives the scale factor reads on one sequence of a synthetic world:
the plain weighted least-squares fit (the paper's) against its robust form (Cauchy
reweighting, docs/architecture.md "The robust plane fit") at several scales and refit counts.

Each variant is fitted twice per frame with the plane net's mask (weights mask^3, every 4th
pixel in each direction as in training): on the predicted depth (the factor training sees)
and on the exact depth (1 when the mask holds only the road: what is left is the mask's
error). The road's true ratio, median(exact / predicted) over the road's pixels, is what a
right factor would read on the predicted depth.

    monoscale infer --run RUN --input WORLD/sequences/05 --out OUT --npy
    python tools/plane_fit_variants.py --world WORLD --sequence 05 --infer OUT

Reads WORLD/world.toml ([intrinsics], [world] camera_height_m, depth_png_scale),
WORLD/depth/NN/*.png, WORLD/ground/NN/*.png, OUT/npy/*.npy and OUT/mask/*.png (8-bit).
Needs numpy and Pillow. The fits here are a numpy twin of monoscale_geom::fit_plane_robust.
"""

import argparse
import sys
import tomllib
from pathlib import Path

import numpy as np
from PIL import Image

SUBSAMPLE = 4
MASK_WEIGHT_POWER = 3
MAX_SCORED_DEPTH_M = 80.0


def fit(points, weights):
    """Weighted least squares n = (P^T W P)^-1 P^T W 1; returns (unit normal, height)."""
    weighted = points * weights
    n = np.linalg.solve(weighted @ points.T, weighted.sum(axis=1))
    n /= np.linalg.norm(n)
    return n, float((weights * (n @ points)).sum() / weights.sum())


def robust_fit(points, weights, cauchy_scale, refits):
    """The plain fit, then `refits` refits with Cauchy weights of the relative residual."""
    n, h = fit(points, weights)
    for _ in range(refits if cauchy_scale > 0 else 0):
        if h <= 0:
            break
        r = (n @ points - h) / h
        n, h = fit(points, weights / (1.0 + (r / cauchy_scale) ** 2))
    return n, h


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--world", type=Path, required=True)
    ap.add_argument("--sequence", default="05")
    ap.add_argument("--infer", type=Path, required=True, help="monoscale infer --npy output")
    ap.add_argument("--every", type=int, default=3, help="use every n-th frame")
    ap.add_argument("--scales", type=float, nargs="+", default=[0.05, 0.1])
    ap.add_argument("--refits", type=int, nargs="+", default=[1, 3, 5, 10])
    args = ap.parse_args()

    world = tomllib.loads((args.world / "world.toml").read_text())
    k = world["intrinsics"]
    known_h = world["world"]["camera_height_m"]
    png_scale = world["depth_png_scale"]
    frames = sorted((args.infer / "npy").glob("*.npy"))[:: args.every]
    if not frames:
        sys.exit(f"{args.infer / 'npy'}: no .npy depth maps (run monoscale infer with --npy)")

    variants = [("plain (the paper's)", 0.0, 0)] + [
        (f"Cauchy c = {c}, {n} refits", c, n) for c in args.scales for n in args.refits
    ]
    factors = {name: ([], []) for name, _, _ in variants}
    road_ratios = []
    for npy in frames:
        predicted = np.load(npy).astype(np.float64)
        h, w = predicted.shape
        depth_png = args.world / "depth" / args.sequence / f"{npy.stem}.png"
        exact = np.asarray(Image.open(depth_png), dtype=np.float64) / png_scale
        road = np.asarray(Image.open(args.world / "ground" / args.sequence / f"{npy.stem}.png")) > 0
        mask = np.asarray(Image.open(args.infer / "mask" / f"{npy.stem}.png"), np.float64) / 255.0
        if exact.shape != predicted.shape or mask.shape != predicted.shape:
            sys.exit(f"{npy.stem}: exact depth, mask and prediction differ in size")
        scored = road & (exact > 0) & (exact <= MAX_SCORED_DEPTH_M)
        road_ratios.append(np.median(exact[scored] / predicted[scored]))

        v, u = np.mgrid[0:h:SUBSAMPLE, 0:w:SUBSAMPLE]
        rays = np.stack([(u - k["cx"]) / k["fx"], (v - k["cy"]) / k["fy"], np.ones(u.shape)])
        rays = rays.reshape(3, -1)
        sub = (slice(0, h, SUBSAMPLE), slice(0, w, SUBSAMPLE))
        weights = (mask[sub] ** MASK_WEIGHT_POWER).reshape(-1)
        has_exact = (exact[sub] > 0).reshape(-1)
        for name, c, n in variants:
            _, h_pred = robust_fit(rays * predicted[sub].reshape(-1), weights, c, n)
            _, h_exact = robust_fit(
                rays[:, has_exact] * exact[sub].reshape(-1)[has_exact], weights[has_exact], c, n
            )
            factors[name][0].append(known_h / h_pred)
            factors[name][1].append(known_h / h_exact)

    print(f"{len(frames)} frames of sequence {args.sequence}; road's exact / predicted depth "
          f"{np.mean(road_ratios):.3f}")
    print("| plane fit | factor, predicted depth (mean ± std) | factor, exact depth |")
    print("|---|---|---|")
    for name, _, _ in variants:
        pred, ex = (np.array(f) for f in factors[name])
        print(f"| {name} | {pred.mean():.3f} ± {pred.std():.3f} | {ex.mean():.3f} ± {ex.std():.3f} |")


if __name__ == "__main__":
    main()
