#!/usr/bin/env python3
"""PyTorch twin of one stage-3 training iteration, for `monoscale bench train` (a benchmark, never a test).

The same iteration as monoscale_learn::train::depth_pose_objective with the paper's scale terms
(crates/monoscale-learn/src/train/objective.rs), op for op where it matters for time:

- depth on the 3 frames of each sample in one batch, egomotion on 4 pairs (target, prev),
  (target, next), (prev, target), (next, target) with their flows, the SE(3) exponential;
- reprojection and bilinear sampling (F.grid_sample, padding_mode="border",
  align_corners=False); photometric error 0.85 SSIM (3x3 reflect-padded average pool,
  C1 = 0.01^2, C2 = 0.03^2) + 0.15 L1 with the per-pixel minimum over sources and auto-mask;
  inverse reconstruction, edge-aware smoothness on mean-normalised disparity, depth and pose
  consistency;
- the frozen plane net's mask (eval mode, no gradient), cubed, 4x subsampled, the weighted
  least-squares plane fit solved in closed form (adjugate / determinant), s = h_known / h, the
  depth-scaling and translation-scaling losses; weights of the kitti preset in epoch 1 (the
  second, where the scale terms count);
- backward, Adam (eps 1e-8; lr 1e-4 depth, 2e-4 egomotion).

Inputs are random but fixed tensors of the loader's shapes (images in [0, 1], flows in pixels,
the synthetic world's intrinsics, camera height 1.70 m); preparing them is not timed. Prints one
JSON object: train_step_s (minimum over the timed steps after one warm-up) and the trainable
parameter counts, which monoscale checks against its own.

Usage: torch_train_step.py [--threads 2] [--height 192 --width 640] [--batch 6]
                           [--width-multiplier 1.0] [--iters 2]
"""

import argparse
import json
import math
import time

import torch
import torch.nn.functional as F

from torch_nets import DepthNet, EgomotionNet, PlaneNet, param_count

SSIM_C1 = 0.01**2
SSIM_C2 = 0.03**2
INVALID_ERROR = 10.0
MIN_MASK_SUM = 1e-6
MIN_PROJECTION_DEPTH_M = 1e-3
MIN_MEAN_DISP = 1e-7
MIN_DEPTH_SUM_M = 1e-3
MIN_TARGET_DEPTH_M = 1e-3
SMALL_ANGLE_RAD = 0.1
PLANE_DOWNSAMPLE = 4
MIN_TOTAL_WEIGHT = 1e-6
MIN_RELATIVE_DET = 1e-7
MIN_HEIGHT_M = 1e-3
MIN_NORMAL_NORM = 1e-12

SSIM_WEIGHT = 0.85
# The kitti preset's weights in epoch 1: translation scaling 0.6 * (1 + min(2 * 1, 9)).
WEIGHTS = {
    "reconstruction": 1.0,
    "inverse_reconstruction": 0.3,
    "smoothness": 0.05,
    "depth_consistency": 0.14,
    "pose_consistency": 5.0,
    "depth_scaling": 0.02,
    "translation_scaling": 0.6 * (1.0 + min(2.0 * 1, 9.0)),
}


def masked_mean(values, mask):
    total = mask.sum().clamp_min(MIN_MASK_SUM)
    return (values.masked_fill(mask == 0, 0.0) * mask).sum() / total


def local_mean(x):
    return F.avg_pool2d(F.pad(x, (1, 1, 1, 1), mode="reflect"), 3, 1)


def ssim_dissimilarity(a, b):
    mu_a, mu_b = local_mean(a), local_mean(b)
    sigma_a = local_mean(a * a) - mu_a * mu_a
    sigma_b = local_mean(b * b) - mu_b * mu_b
    sigma_ab = local_mean(a * b) - mu_a * mu_b
    numerator = (2 * mu_a * mu_b + SSIM_C1) * (2 * sigma_ab + SSIM_C2)
    denominator = (mu_a * mu_a + mu_b * mu_b + SSIM_C1) * (sigma_a + sigma_b + SSIM_C2)
    ssim = numerator / denominator.clamp_min(SSIM_C1 * SSIM_C2)
    return ((1 - ssim) * 0.5).clamp(0, 1)


def photometric_error(a, b):
    l1 = (a - b).abs().mean(1, keepdim=True)
    ssim = ssim_dissimilarity(a, b).mean(1, keepdim=True)
    return SSIM_WEIGHT * ssim + (1 - SSIM_WEIGHT) * l1


def min_over_sources(errors, valid):
    masked = [e * v + (1 - v) * INVALID_ERROR for e, v in zip(errors, valid)]
    minimum = torch.cat(masked, 1).min(1, keepdim=True).values
    return minimum, torch.cat(valid, 1).max(1, keepdim=True).values


def auto_mask(min_reprojection, min_identity):
    return (min_reprojection.detach() < min_identity.detach()).float()


def edge_aware_smoothness(disp, image):
    mean = disp.mean(2, keepdim=True).mean(3, keepdim=True).clamp_min(MIN_MEAN_DISP)
    d = disp / mean

    def dx(x):
        return (x[..., :, 1:] - x[..., :, :-1]).abs()

    def dy(x):
        return (x[..., 1:, :] - x[..., :-1, :]).abs()

    weight_x = torch.exp(-dx(image).mean(1, keepdim=True))
    weight_y = torch.exp(-dy(image).mean(1, keepdim=True))
    return (dx(d) * weight_x).mean() + (dy(d) * weight_y).mean()


def hat(w):
    x, y, z = w[:, 0:1], w[:, 1:2], w[:, 2:3]
    zero = torch.zeros_like(x)
    return torch.cat([zero, -z, y, z, zero, -x, -y, x, zero], 1).reshape(-1, 3, 3)


def se3_exp(pose):
    """[v, w] -> [B, 4, 4], with the Taylor branch below 0.1 rad (monoscale's se3_exp)."""
    b = pose.shape[0]
    v, w = pose[:, :3], pose[:, 3:]
    t2 = (w * w).sum(1, keepdim=True)
    small = t2 < SMALL_ANGLE_RAD**2
    t4 = t2 * t2
    a_series = 1 - t2 / 6 + t4 / 120
    b_series = 0.5 - t2 / 24 + t4 / 720
    c_series = 1 / 6 - t2 / 120 + t4 / 5040
    safe = t2.masked_fill(small, 1.0)
    theta = safe.sqrt()
    sin, half_sin = theta.sin(), (0.5 * theta).sin()
    a_closed = sin / theta
    b_closed = 2 * half_sin * half_sin / safe
    c_closed = (theta - sin) / (safe * theta)

    def pick(series, closed):
        return torch.where(small, series, closed).reshape(b, 1, 1)

    a, bb, c = pick(a_series, a_closed), pick(b_series, b_closed), pick(c_series, c_closed)
    w_hat = hat(w)
    w_hat_sq = w_hat @ w_hat
    eye = torch.eye(3).expand(b, 3, 3)
    rotation = eye + w_hat * a + w_hat_sq * bb
    left_jacobian = eye + w_hat * bb + w_hat_sq * c
    translation = left_jacobian @ v.reshape(b, 3, 1)
    return compose(rotation, translation)


def compose(rotation, translation):
    b = rotation.shape[0]
    bottom = torch.tensor([[[0.0, 0.0, 0.0, 1.0]]]).expand(b, 1, 4)
    return torch.cat([torch.cat([rotation, translation], 2), bottom], 1)


def translation_of(t):
    return t[:, :3, 3]


def pixel_grid(h, w):
    index = torch.arange(h * w)
    u, v = (index % w).float(), (index // w).float()
    return torch.stack([u, v, torch.ones(h * w)], 0).reshape(1, 3, h * w)


def reproject(depth, t_source_target, k, inv_k):
    b, _, h, w = depth.shape
    n = h * w
    points = (inv_k @ pixel_grid(h, w).expand(b, 3, n)) * depth.reshape(b, 1, n)
    points = t_source_target[:, :3, :3] @ points + t_source_target[:, :3, 3:4]
    z = points[:, 2:3]
    image = k @ points
    pixels = image[:, :2] / image[:, 2:3].clamp_min(MIN_PROJECTION_DEPTH_M)
    u, v = pixels[:, 0:1], pixels[:, 1:2]
    inside = (z > MIN_PROJECTION_DEPTH_M) & (u >= -0.5) & (u <= w - 0.5) & (v >= -0.5) & (v <= h - 0.5)
    x = (u + 0.5) * (2.0 / w) - 1.0
    y = (v + 0.5) * (2.0 / h) - 1.0
    grid = torch.cat([x, y], 1).transpose(1, 2).reshape(b, h, w, 2)
    return grid, z.reshape(b, 1, h, w), inside.float().reshape(b, 1, h, w)


def sample(source, grid):
    return F.grid_sample(source, grid, mode="bilinear", padding_mode="border", align_corners=False)


def adjugate_and_det(m):
    b = m.shape[0]

    def e(r, c):
        return m[:, r, c].reshape(b, 1)

    a, bb, c = e(0, 0), e(0, 1), e(0, 2)
    d, ee, f = e(1, 0), e(1, 1), e(1, 2)
    g, h, i = e(2, 0), e(2, 1), e(2, 2)
    adj = torch.cat(
        [
            ee * i - f * h, c * h - bb * i, bb * f - c * ee,
            f * g - d * i, a * i - c * g, c * d - a * f,
            d * h - ee * g, bb * g - a * h, a * ee - bb * d,
        ],
        1,
    )
    det = a * adj[:, 0:1] + bb * adj[:, 3:4] + c * adj[:, 6:7]
    return adj.reshape(b, 3, 3), det.reshape(b, 1, 1)


def fit_ground_plane(mask, depth, inv_k, heights):
    """Weighted least squares n = (P^T W P)^-1 P^T W 1 on the 4x subsampled, mask-cubed points."""
    mask = F.avg_pool2d(mask, 1, PLANE_DOWNSAMPLE)
    depth = F.avg_pool2d(depth, 1, PLANE_DOWNSAMPLE)
    b, _, h, w = depth.shape
    n = h * w
    step = torch.tensor([[[float(PLANE_DOWNSAMPLE)], [float(PLANE_DOWNSAMPLE)], [1.0]]])
    pixels = (pixel_grid(h, w) * step).expand(b, 3, n)
    points = (inv_k @ pixels) * depth.reshape(b, 1, n)
    weights = mask.pow(3).reshape(b, 1, n)
    total = weights.sum(2, keepdim=True)
    has_weight = total > MIN_TOTAL_WEIGHT
    total_safe = total.masked_fill(~has_weight, 1.0)
    weighted = points * weights
    moments = (weighted @ points.transpose(1, 2)) / total_safe
    rhs = weighted.sum(2, keepdim=True) / total_safe
    adj, det = adjugate_and_det(moments)
    trace = moments.diagonal(dim1=1, dim2=2).sum(1).reshape(b, 1, 1)
    spans = (det > (trace / 3).pow(3) * MIN_RELATIVE_DET) & has_weight
    det_safe = det.masked_fill(~spans, 1.0)
    adj = torch.where(spans.expand(b, 3, 3), adj, torch.eye(3).expand(b, 3, 3))
    down = torch.tensor([[[0.0], [1.0], [0.0]]]).expand(b, 3, 1)
    rhs = torch.where(spans.expand(b, 3, 1), rhs, down)
    normal = (adj @ rhs) / det_safe
    norm = (normal * normal).sum(1, keepdim=True).clamp_min(MIN_NORMAL_NORM**2).sqrt()
    unit = normal / norm
    height = ((points * unit).sum(1, keepdim=True) * weights).sum(2, keepdim=True) / total_safe
    known = torch.tensor(heights).reshape(b, 1, 1)
    valid = spans & (height > MIN_HEIGHT_M)
    height_safe = torch.where(valid, height.detach(), known)
    scale = (known / height_safe).masked_fill(~valid, 1.0)
    return scale.reshape(b), valid.float().reshape(b)


def depth_scaling_loss(depth, scale, valid):
    b = depth.shape[0]
    target = depth.detach() * scale.detach().reshape(b, 1, 1, 1)
    relative = (depth - target).abs() / target.clamp_min(MIN_TARGET_DEPTH_M)
    return masked_mean(relative.mean(1).mean(1).mean(1), valid)


def translation_scaling_loss(translation, scale, valid):
    b = translation.shape[0]
    target = translation.detach() * scale.detach().reshape(b, 1)
    return masked_mean((translation - target).abs().mean(1), valid)


def objective(depth_net, ego_net, plane_net, x):
    """The stage-3 loss total of depth_pose_objective with ScaleLosses::PAPER."""
    b = x["targets"].shape[0]
    t_in, s0_in, s1_in = x["targets"], x["sources"][0], x["sources"][1]
    disp, depth = depth_net(torch.cat([t_in, s0_in, s1_in]))
    depth_t, depth_s = depth[:b], [depth[b : 2 * b], depth[2 * b :]]
    pose = ego_net(
        torch.cat([t_in, t_in, s0_in, s1_in]),
        torch.cat([s0_in, s1_in, t_in, t_in]),
        torch.cat([x["flows"][0], x["flows"][1], x["inverse_flows"][0], x["inverse_flows"][1]]),
    )
    transforms = se3_exp(pose)
    forward = [transforms[:b], transforms[b : 2 * b]]
    inverse = [transforms[2 * b : 3 * b], transforms[3 * b :]]
    k, inv_k, targets, sources = x["k"], x["inv_k"], x["targets"], x["sources"]

    reprojections = [reproject(depth_t, forward[i], k, inv_k) for i in range(2)]
    errors = [photometric_error(targets, sample(sources[i], reprojections[i][0])) for i in range(2)]
    identity = [photometric_error(targets, sources[i]) for i in range(2)]
    min_error, any_valid = min_over_sources(errors, [r[2] for r in reprojections])
    min_identity = torch.cat(identity, 1).min(1, keepdim=True).values
    reconstruction = masked_mean(min_error, auto_mask(min_error, min_identity) * any_valid)

    inverse_terms = []
    for i in range(2):
        grid, _, valid = reproject(depth_s[i], inverse[i], k, inv_k)
        error = photometric_error(sources[i], sample(targets, grid))
        keep = auto_mask(error, photometric_error(sources[i], targets)) * valid
        inverse_terms.append(masked_mean(error, keep))
    inverse_reconstruction = sum(inverse_terms) / 2

    smoothness = edge_aware_smoothness(disp, torch.cat([targets, sources[0], sources[1]]))
    consistency = []
    for i in range(2):
        grid, depth_in_source, valid = reprojections[i]
        sampled = sample(depth_s[i], grid)
        difference = (depth_in_source - sampled).abs()
        total = (depth_in_source + sampled).clamp_min(MIN_DEPTH_SUM_M)
        consistency.append(masked_mean(difference / total, valid))
    depth_consistency = sum(consistency) / 2
    pose_consistency = sum(translation_of(forward[i] @ inverse[i]).abs().mean() for i in range(2)) / 2

    with torch.no_grad():
        mask = plane_net(t_in)
    scale, valid = fit_ground_plane(mask, depth_t, inv_k, x["heights"])
    depth_scaling = depth_scaling_loss(depth_t, scale, valid)
    translation_scaling = (
        sum(translation_scaling_loss(translation_of(t), scale, valid) for t in forward) / 2
    )
    terms = {
        "reconstruction": reconstruction,
        "inverse_reconstruction": inverse_reconstruction,
        "smoothness": smoothness,
        "depth_consistency": depth_consistency,
        "pose_consistency": pose_consistency,
        "depth_scaling": depth_scaling,
        "translation_scaling": translation_scaling,
    }
    return sum(WEIGHTS[name] * value for name, value in terms.items())


def inputs(b, h, w):
    """Random but fixed tensors of the loader's shapes; the synthetic world's intrinsics."""
    fx, fy, cx, cy = 0.58 * w, 1.92 * h, 0.5 * w, 0.5 * h
    k = torch.tensor([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]]).expand(b, 3, 3).contiguous()
    inv_k = torch.tensor([[1 / fx, 0, -cx / fx], [0, 1 / fy, -cy / fy], [0, 0, 1.0]])
    return {
        "targets": torch.rand(b, 3, h, w),
        "sources": [torch.rand(b, 3, h, w), torch.rand(b, 3, h, w)],
        "flows": [2 * torch.randn(b, 2, h, w), 2 * torch.randn(b, 2, h, w)],
        "inverse_flows": [2 * torch.randn(b, 2, h, w), 2 * torch.randn(b, 2, h, w)],
        "k": k,
        "inv_k": inv_k.expand(b, 3, 3).contiguous(),
        "heights": [1.70] * b,
    }


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--height", type=int, default=192)
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--batch", type=int, default=6)
    p.add_argument("--width-multiplier", type=float, default=1.0)
    p.add_argument("--iters", type=int, default=2)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)

    m = a.width_multiplier
    depth_net, ego_net = DepthNet(width_multiplier=m), EgomotionNet(width_multiplier=m)
    plane_net = PlaneNet(width_multiplier=m)
    depth_net.train()
    ego_net.train()
    plane_net.eval()
    for param in plane_net.parameters():
        param.requires_grad_(False)
    opt_depth = torch.optim.Adam(depth_net.parameters(), lr=1e-4, betas=(0.9, 0.999), eps=1e-8)
    opt_ego = torch.optim.Adam(ego_net.parameters(), lr=2e-4, betas=(0.9, 0.999), eps=1e-8)
    x = inputs(a.batch, a.height, a.width)

    def train_step():
        opt_depth.zero_grad(set_to_none=True)
        opt_ego.zero_grad(set_to_none=True)
        total = objective(depth_net, ego_net, plane_net, x)
        value = total.item()  # monoscale reads its loss back too (the trainer's finiteness check)
        if not math.isfinite(value):
            raise RuntimeError(f"non-finite loss {value}")
        total.backward()
        opt_depth.step()
        opt_ego.step()

    train_step()  # warm-up
    times = []
    for _ in range(max(1, a.iters)):
        start = time.perf_counter()
        train_step()
        times.append(time.perf_counter() - start)
    print(json.dumps({
        "torch_version": torch.__version__,
        "threads": torch.get_num_threads(),
        "train_step_s": min(times),
        "depth_params": param_count(depth_net),
        "egomotion_params": param_count(ego_net),
        "plane_params": param_count(plane_net),
    }))


if __name__ == "__main__":
    main()
