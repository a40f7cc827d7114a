"""The egomotion net's layers in PyTorch, timed as `cargo run --release -p monoscale-learn
--example egomotion_layers` times monoscale's: each block's convolution and its group norm +
ReLU alone (batch 1, no gradients), the fastest of 20 runs after a warm-up. The shapes are the
net's at HEIGHT x WIDTH (default 192 x 640): seven stride-2 convolutions, kernels 7, 5 and 3,
widths 16 to 256, no bias, group norm with 16 groups.

    python bench/torch_egomotion_layers.py [HEIGHT WIDTH]
"""

import os
import sys
import time

import torch

KERNELS = [7, 5, 3, 3, 3, 3, 3]
WIDTHS = [16, 32, 64, 128, 256, 256, 256]
IN_CHANNELS = 8
GROUPS = 16
RUNS = 20


def fastest(f):
    f()
    best = float("inf")
    for _ in range(RUNS):
        start = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - start)
    return best


def main():
    height, width = (int(a) for a in sys.argv[1:3]) if len(sys.argv) == 3 else (192, 640)
    torch.set_num_threads(len(os.sched_getaffinity(0)))
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, {height}x{width}")
    x = torch.rand(1, IN_CHANNELS, height, width)
    with torch.no_grad():
        for i, (k, c_out) in enumerate(zip(KERNELS, WIDTHS)):
            conv = torch.nn.Conv2d(x.shape[1], c_out, k, stride=2, padding=k // 2, bias=False)
            norm = torch.nn.GroupNorm(GROUPS, c_out)
            conv_s = fastest(lambda: conv(x))
            y = conv(x)
            norm_s = fastest(lambda: torch.relu(norm(y)))
            flops = 2 * c_out * x.shape[1] * k * k * y.shape[2] * y.shape[3]
            print(
                f"block {i}: {x.shape[1]}x{x.shape[2]}x{x.shape[3]} -> "
                f"{c_out}x{y.shape[2]}x{y.shape[3]} ({k}x{k}): conv {conv_s * 1e3:.3f} ms "
                f"({flops / conv_s / 1e9:.0f} GFLOP/s), group norm + ReLU {norm_s * 1e3:.3f} ms"
            )
            x = torch.relu(norm(y))


if __name__ == "__main__":
    main()
