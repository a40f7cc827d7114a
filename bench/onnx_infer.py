"""Times the exported depth and egomotion nets in ONNX Runtime and OpenVINO on the CPU.

Usage: python3 bench/onnx_infer.py EXPORT_DIR (or --export-dir EXPORT_DIR) [--threads 2]
                                   [--runs 20] [--warmup 3] [--runtimes onnxruntime,openvino]

EXPORT_DIR is the output of `monoscale export onnx` (for the reference size:
`--height 192 --width 640`); `monoscale bench nets` calls this script on its own export.
Each net runs at batch 1 on random inputs of the size model.json gives, `--warmup` untimed
runs, then `--runs` timed ones, in each runtime given: ONNX Runtime (CPU provider, all graph
optimisations, `--threads` intra-op threads) and OpenVINO (CPU device, f32 inference
precision, `--threads` inference threads, latency mode). A runtime whose package cannot be
imported is skipped and named with the reason. Prints one JSON object on one line: the
minimum and median seconds per net and runtime, the versions, the thread count and the CPU.
"""

import argparse
import json
import os
import statistics
import time

import numpy as np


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


def timed(run, warmup, runs):
    for _ in range(warmup):
        run()
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return {"min_s": min(times), "median_s": statistics.median(times), "runs": runs}


def onnxruntime_runner(threads):
    import onnxruntime as ort

    def load(path, feeds):
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        session = ort.InferenceSession(path, options, providers=["CPUExecutionProvider"])
        return lambda: session.run(None, feeds)

    return ort.__version__, load


def openvino_runner(threads):
    import openvino as ov

    core = ov.Core()

    def load(path, feeds):
        config = {
            "INFERENCE_PRECISION_HINT": "f32",
            "INFERENCE_NUM_THREADS": str(threads),
            "PERFORMANCE_HINT": "LATENCY",
        }
        compiled = core.compile_model(core.read_model(path), "CPU", config)
        request = compiled.create_infer_request()
        return lambda: request.infer(feeds)

    return ov.__version__, load


RUNNERS = {"onnxruntime": onnxruntime_runner, "openvino": openvino_runner}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("export_dir", nargs="?")
    parser.add_argument("--export-dir", dest="export_dir_option")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--runtimes", default="onnxruntime,openvino")
    args = parser.parse_args()
    export_dir = args.export_dir or args.export_dir_option
    if export_dir is None:
        parser.error("give the export folder (EXPORT_DIR or --export-dir)")
    with open(os.path.join(export_dir, "model.json")) as f:
        manifest = json.load(f)
    rng = np.random.default_rng(0)
    feeds = {
        net: feeds_for(entry, rng)
        for net, entry in manifest["nets"].items()
        if net in ("depth", "egomotion")
    }
    runtimes, skipped = {}, {}
    for name in [r for r in args.runtimes.split(",") if r]:
        if name not in RUNNERS:
            skipped[name] = "unknown runtime (onnxruntime, openvino)"
            continue
        try:
            version, load = RUNNERS[name](args.threads)
        except ImportError as e:
            skipped[name] = f"cannot import it: {e}"
            continue
        nets = {}
        for net, net_feeds in feeds.items():
            path = os.path.join(export_dir, manifest["nets"][net]["file"])
            nets[net] = timed(load(path, net_feeds), args.warmup, args.runs)
        runtimes[name] = {"version": version, "nets": nets}
    print(
        json.dumps(
            {
                "height": manifest["image"]["height"],
                "width": manifest["image"]["width"],
                "batch": 1,
                "threads": args.threads,
                "cpu": cpu_model(),
                "runtimes": runtimes,
                "skipped": skipped,
            }
        )
    )


if __name__ == "__main__":
    main()
