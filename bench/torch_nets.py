#!/usr/bin/env python3
"""PyTorch twin of monoscale's networks, for `monoscale bench nets` (a benchmark, never a test).

Builds the same architectures as crates/monoscale-learn/src/nets (ResNet18 encoder in
torchvision's layout, the additive-skip U-Net depth decoder, the weight-standardised
egomotion net), times the same workloads on the CPU and prints one JSON object:

  infer_depth_s, infer_egomotion_s, infer_s   depth + egomotion inference, batch 1
  train_s, train_nets_only_s                  one nets-only training step on a 3-frame sample
                                              (placeholder loss; torch_train_step.py times
                                              the full iteration)
  depth_params, egomotion_params              trainable parameters (monoscale checks they
                                              equal its own: the same architectures)
  isa                                         the instruction sets PyTorch's kernels run
                                              with: ATen's CPU capability, and the ones
                                              oneDNN and MKL report (monoscale checks them
                                              against `--isa`, which sets
                                              ATEN_CPU_CAPABILITY, ONEDNN_MAX_CPU_ISA and
                                              MKL_ENABLE_INSTRUCTIONS)

Times are the minimum over the timed runs after one warm-up (the machine may be shared; the
least disturbed run is the one to compare), as in `monoscale bench nets`.

Usage: torch_nets.py [--threads 2] [--height 192 --width 640]
                     [--train-height 192 --train-width 640] [--infer-iters 5 --train-iters 3]
"""

import argparse
import ctypes
import json
import math
import os
import sys
import tempfile
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

ENC_WIDTHS = [64, 64, 128, 256, 512]
EGO_KERNELS = [7, 5, 3, 3, 3, 3, 3]
EGO_WIDTHS = [16, 32, 64, 128, 256, 256, 256]


def normalize(x):
    return (x - 0.45) / 0.22


def scaled_width(channels, width_multiplier):
    """A reference channel count times the multiplier, rounded half away from zero (Rust's
    `f64::round`), at least 1: monoscale's `scaled_width`."""
    return max(1, int(math.floor(channels * width_multiplier + 0.5)))


class BasicBlock(nn.Module):
    def __init__(self, cin, cout, stride):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.downsample = None
        if stride != 1 or cin != cout:
            self.downsample = nn.Sequential(
                nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout)
            )

    def forward(self, x):
        shortcut = x if self.downsample is None else self.downsample(x)
        y = F.relu(self.bn1(self.conv1(x)))
        return F.relu(self.bn2(self.conv2(y)) + shortcut)


class Encoder(nn.Module):
    def __init__(self, width_multiplier=1.0):
        super().__init__()
        w = [scaled_width(c, width_multiplier) for c in ENC_WIDTHS]
        self.channels = w
        self.conv1 = nn.Conv2d(3, w[0], 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(w[0])
        layers = []
        for i in range(1, 5):
            stride = 1 if i == 1 else 2
            layers.append(nn.Sequential(BasicBlock(w[i - 1], w[i], stride), BasicBlock(w[i], w[i], 1)))
        self.layer1, self.layer2, self.layer3, self.layer4 = layers

    def forward(self, image):
        f0 = F.relu(self.bn1(self.conv1(normalize(image))))
        x = F.max_pool2d(f0, 3, 2, 1)
        f1 = self.layer1(x)
        f2 = self.layer2(f1)
        f3 = self.layer3(f2)
        f4 = self.layer4(f3)
        return [f0, f1, f2, f3, f4]


class ReflectConv(nn.Module):
    def __init__(self, cin, cout):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, 3)

    def forward(self, x):
        return self.conv(F.pad(x, (1, 1, 1, 1), mode="reflect"))


class DepthNet(nn.Module):
    def __init__(self, min_depth=1.8, max_depth=80.0, width_multiplier=1.0):
        super().__init__()
        self.encoder = Encoder(width_multiplier)
        c = self.encoder.channels
        outs = [c[3], c[2], c[1], c[0], max(1, c[0] // 2)]
        ins = [c[4]] + outs[:-1]
        self.conv_in = nn.ModuleList(ReflectConv(i, o) for i, o in zip(ins, outs))
        self.conv_out = nn.ModuleList(ReflectConv(o, o) for o in outs)
        self.head = ReflectConv(outs[-1], 1)
        self.min_disp, self.max_disp = 1.0 / max_depth, 1.0 / min_depth
        self.min_depth, self.max_depth = min_depth, max_depth

    def body(self, image):
        """Encoder and decoder body: the 32-channel full-resolution map before the head."""
        f = self.encoder(image)
        skips = [f[3], f[2], f[1], f[0], None]
        x = f[4]
        for conv_in, conv_out, skip in zip(self.conv_in, self.conv_out, skips):
            x = F.interpolate(F.elu(conv_in(x)), scale_factor=2, mode="nearest")
            if skip is not None:
                x = x + skip
            x = F.elu(conv_out(x))
        return x

    def forward(self, image):
        disp = self.min_disp + (self.max_disp - self.min_disp) * torch.sigmoid(self.head(self.body(image)))
        return disp, (1.0 / disp).clamp(self.min_depth, self.max_depth)


class PlaneNet(DepthNet):
    """The plane net: the depth net's encoder and decoder body, a 3x3 conv 32 -> 1, sigmoid."""

    def forward(self, image):
        return torch.sigmoid(self.head(self.body(image)))


class WsConv(nn.Conv2d):
    def forward(self, x):
        w = self.weight
        mean = w.mean(dim=(1, 2, 3), keepdim=True)
        centred = w - mean
        std = (centred.square().mean(dim=(1, 2, 3), keepdim=True) + 1e-5).sqrt()
        return F.conv2d(x, centred / std, None, self.stride, self.padding)


class EgomotionNet(nn.Module):
    def __init__(self, width_multiplier=1.0, groups=16, translation_scale=0.3, rotation_scale=0.01):
        super().__init__()
        blocks, cin = [], 8
        for k, c in zip(EGO_KERNELS, EGO_WIDTHS):
            c = -(-scaled_width(c, width_multiplier) // groups) * groups  # a multiple of groups
            blocks += [WsConv(cin, c, k, 2, k // 2, bias=False), nn.GroupNorm(groups, c), nn.ReLU()]
            cin = c
        self.blocks = nn.Sequential(*blocks)
        self.pose = nn.Conv2d(cin, 6, 1)
        self.translation_scale, self.rotation_scale = translation_scale, rotation_scale

    def forward(self, target, source, flow):
        x = torch.cat([normalize(target), normalize(source), flow], 1)
        pose = self.pose(self.blocks(x)).mean(dim=(2, 3))
        return torch.cat([pose[:, :3] * self.translation_scale, pose[:, 3:] * self.rotation_scale], 1)


def best_time(fn, iters, warmup=1):
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(max(1, iters)):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def printed_by_native_code(run):
    """What `run` prints on the process's stdout from C/C++ (oneDNN's and MKL's verbose
    modes write there, not through Python's sys.stdout)."""
    with tempfile.TemporaryFile(mode="w+") as capture:
        sys.stdout.flush()
        saved = os.dup(1)
        os.dup2(capture.fileno(), 1)
        try:
            run()
        finally:
            ctypes.CDLL(None).fflush(None)
            os.dup2(saved, 1)
            os.close(saved)
        capture.seek(0)
        return capture.read()


def instruction_sets():
    """The instruction sets PyTorch runs these nets with: ATen's CPU capability (its
    vectorised kernels), and the ones oneDNN (the convolutions) and MKL (matrix products)
    print in their verbose modes; None where a library is not built in or printed none."""

    def onednn_conv():
        with torch.no_grad(), torch.backends.mkldnn.verbose(torch.backends.mkldnn.VERBOSE_ON):
            F.conv2d(torch.rand(1, 64, 32, 32), torch.rand(64, 64, 3, 3), padding=1)

    def mkl_matmul():
        with torch.backends.mkl.verbose(torch.backends.mkl.VERBOSE_ON):
            torch.rand(64, 64) @ torch.rand(64, 64)

    def reported(run, marker):
        try:
            text = printed_by_native_code(run)
        except (RuntimeError, AttributeError):
            return None
        for line in text.splitlines():
            if marker in line:
                return line.split(marker, 1)[1].strip()
        return None

    return {
        "aten": torch.backends.cpu.get_cpu_capability(),
        "onednn": reported(onednn_conv, "isa:"),
        "mkl": reported(mkl_matmul, "architecture "),
    }


def param_count(net):
    return sum(p.numel() for p in net.parameters())


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--height", type=int, default=192)
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--train-height", type=int, default=192)
    p.add_argument("--train-width", type=int, default=640)
    p.add_argument("--infer-iters", type=int, default=5)
    p.add_argument("--train-iters", type=int, default=3)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    # Before anything else runs: oneDNN prints its instruction set at its first primitive.
    isa = instruction_sets()

    depth, ego = DepthNet(), EgomotionNet()
    h, w = a.height, a.width
    image = torch.rand(1, 3, h, w)
    source = torch.rand(1, 3, h, w)
    flow = torch.randn(1, 2, h, w)
    depth.eval()
    ego.eval()
    with torch.no_grad():
        infer_depth = best_time(lambda: depth(image), a.infer_iters)
        infer_ego = best_time(lambda: ego(image, source, flow), a.infer_iters)

    depth.train()
    ego.train()
    th, tw = a.train_height, a.train_width
    frames = torch.rand(3, 3, th, tw)  # source 0, target, source 1
    target = frames[1:2].expand(2, -1, -1, -1)
    sources = frames[0:3:2]
    pair_t = torch.cat([target, sources])  # forward (t, s) then inverse (s, t) pairs
    pair_s = torch.cat([sources, target])
    pair_flow = torch.randn(4, 2, th, tw)
    opt_depth = torch.optim.Adam(depth.parameters(), lr=1e-4, eps=1e-8)
    opt_ego = torch.optim.Adam(ego.parameters(), lr=2e-4, eps=1e-8)

    def train_step():
        opt_depth.zero_grad()
        opt_ego.zero_grad()
        disp, _ = depth(frames)
        pose = ego(pair_t, pair_s, pair_flow)
        loss = disp.mean() + pose.square().mean()
        loss.backward()
        opt_depth.step()
        opt_ego.step()

    train = best_time(train_step, a.train_iters)
    print(json.dumps({
        "torch_version": torch.__version__,
        "threads": torch.get_num_threads(),
        "infer_depth_s": infer_depth,
        "infer_egomotion_s": infer_ego,
        "infer_s": infer_depth + infer_ego,
        "train_s": train,
        "train_nets_only_s": train,
        "depth_params": param_count(depth),
        "egomotion_params": param_count(ego),
        "isa": isa,
    }))


if __name__ == "__main__":
    main()
