"""Runs exported ONNX models in ONNX Runtime on inputs stored as .npy files.

Usage: python3 bench/onnx_run.py JOB.json

JOB.json is a list of {"model": PATH, "inputs": {NAME: NPY}, "outputs": {NAME: NPY}}: each
model runs once on its inputs (float32, as the files hold them) and each named output is
written to its .npy path. Prints one JSON object: the ONNX Runtime version and, per model, the
output shapes. The monoscale tests (crates/monoscale/tests/export_cli.rs) compare the outputs
with the nets' own; the exit status is 0 only when every model ran.
"""

import json
import sys

import numpy as np
import onnxruntime as ort


def run(job):
    options = ort.SessionOptions()
    options.intra_op_num_threads = 2
    session = ort.InferenceSession(
        job["model"], options, providers=["CPUExecutionProvider"]
    )
    feeds = {name: np.load(path) for name, path in job["inputs"].items()}
    names = list(job["outputs"])
    values = session.run(names, feeds)
    shapes = {}
    for name, value in zip(names, values):
        np.save(job["outputs"][name], value)
        shapes[name] = list(value.shape)
    return {"model": job["model"], "shapes": shapes}


def main():
    with open(sys.argv[1]) as f:
        jobs = json.load(f)
    results = [run(job) for job in jobs]
    print(json.dumps({"onnxruntime": ort.__version__, "models": results}))


if __name__ == "__main__":
    main()
