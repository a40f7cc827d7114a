"""Times the exported depth and egomotion nets in ONNX Runtime on the CPU.

Usage: python3 bench/onnx_infer.py EXPORT_DIR [--threads 2] [--runs 20] [--warmup 3]

EXPORT_DIR is the output of `monoscale export onnx` (for the reference size:
`--height 192 --width 640`). Each net runs at batch 1 on random inputs of the size model.json
gives, `--warmup` untimed runs, then `--runs` timed ones; prints one JSON object with the
minimum and median milliseconds per net, the image size, the thread count, the ONNX Runtime
version and the CPU model.
"""

import argparse
import json
import os
import statistics
import time

import numpy as np
import onnxruntime as ort


def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def feeds_for(entry, rng):
    feeds = {}
    for port in entry["inputs"]:
        shape = [1 if d == "N" else d for d in port["shape"]]
        if port["name"] == "flow":
            value = rng.uniform(-8.0, 8.0, shape)
        else:
            value = rng.uniform(0.0, 1.0, shape)
        feeds[port["name"]] = value.astype(np.float32)
    return feeds


def time_net(path, feeds, threads, warmup, runs):
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    session = ort.InferenceSession(path, options, providers=["CPUExecutionProvider"])
    for _ in range(warmup):
        session.run(None, feeds)
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        session.run(None, feeds)
        times.append((time.perf_counter() - start) * 1e3)
    return {"min_ms": min(times), "median_ms": statistics.median(times), "runs": runs}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("export_dir")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=3)
    args = parser.parse_args()
    with open(os.path.join(args.export_dir, "model.json")) as f:
        manifest = json.load(f)
    rng = np.random.default_rng(0)
    results = {}
    for net in ("depth", "egomotion"):
        entry = manifest["nets"].get(net)
        if entry is None:
            continue
        path = os.path.join(args.export_dir, entry["file"])
        feeds = feeds_for(entry, rng)
        results[net] = time_net(path, feeds, args.threads, args.warmup, args.runs)
    print(
        json.dumps(
            {
                "height": manifest["image"]["height"],
                "width": manifest["image"]["width"],
                "batch": 1,
                "threads": args.threads,
                "onnxruntime": ort.__version__,
                "cpu": cpu_model(),
                "nets": results,
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
