#!/usr/bin/env bash
# Times monoscale on a GPU machine that has nothing but a built binary: no Rust toolchain, no
# Python, no network. It runs `monoscale bench nets` (depth + egomotion inference, and the
# nets-only training step) and `monoscale bench train` (one full stage-3 training iteration:
# nets, warp, every loss term, plane fit, backward, Adam) on the GPU and then, for the ratio
# in the same run, on the same machine's CPU, with PyTorch and the ONNX runtimes left out.
#
# Build the binary where the crates can be fetched, then copy it over:
#   cargo build --release -p monoscale --features wgpu   # Vulkan, Metal or DX12
#   cargo build --release -p monoscale --features cuda   # CUDA (docs/performance.md, "GPU
#                                                        # builds": what it downloads)
#
# Usage: bench/gpu.sh --bin PATH [--device cuda:0|wgpu] [--out DIR] [--quick]
#   --device  the GPU device, as `monoscale --device` takes it (default: cuda:0)
#   --out     where the reports go (default: ./bench-gpu); one JSON object per run
#             (nets-<device>.json, train-<device>.json), machine.txt, and the runs' stderr
#   --quick   tiny images and nets, one round: checks the script and the binary, times nothing
#             worth reporting (the tests run it this way with --device cpu)
#
# Prints one JSON object, also written to DIR/report.json: {"device": DEVICE, "nets": {DEVICE:
# report, "cpu": report}, "train": {...}}, each report the JSON that `monoscale bench ...
# --json` prints (docs/performance.md explains its keys). A run that fails stops the script
# with that run's stderr and a non-zero status.
set -euo pipefail

bin=""
device="cuda:0"
out="bench-gpu"
quick=0
while [ $# -gt 0 ]; do
  case "$1" in
    --bin) bin="${2:?--bin needs a path}"; shift 2 ;;
    --device) device="${2:?--device needs a device}"; shift 2 ;;
    --out) out="${2:?--out needs a folder}"; shift 2 ;;
    --quick) quick=1; shift ;;
    -h|--help) sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
    *) echo "bench/gpu.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
if [ -z "$bin" ]; then
  echo "bench/gpu.sh: --bin PATH is required: the monoscale binary built with the GPU feature" >&2
  exit 2
fi
if [ ! -x "$bin" ]; then
  echo "bench/gpu.sh: '$bin' is not an executable file (expected the monoscale binary)" >&2
  exit 2
fi
mkdir -p "$out"

if [ "$quick" = 1 ]; then
  nets_size=(--height 64 --width 64 --train-height 64 --train-width 64
             --rounds 1 --infer-iters 1 --train-iters 1)
  train_size=(--height 64 --width 128 --width-multiplier 0.125 --batch 2 --iters 1 --rounds 1)
else
  nets_size=(--rounds 3)
  train_size=(--rounds 2)
fi

# What ran where, for the docs: the GPU as the driver names it, the CPU, the binary.
{
  echo "date: $(date -u +%Y-%m-%dT%H:%M:%SZ)"
  echo "binary: $bin ($("$bin" --version 2>&1 || true))"
  if command -v nvidia-smi >/dev/null 2>&1; then
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>&1 || true
  else
    echo "gpu: nvidia-smi not found"
  fi
  grep -m1 'model name' /proc/cpuinfo 2>/dev/null || echo "cpu: /proc/cpuinfo not readable"
  echo "cpu cores: $(nproc 2>/dev/null || echo unknown)"
} > "$out/machine.txt"

# stem NAME DEVICE: the path, without extension, of bench NAME's files for DEVICE.
stem() { echo "$out/$1-${2//:/}"; }

# run NAME DEVICE ARGS...: one `monoscale bench` run whose JSON goes to $(stem NAME DEVICE).json.
run() {
  local name="$1" dev="$2"
  shift 2
  local file
  file="$(stem "$name" "$dev")"
  echo "bench/gpu.sh: monoscale bench $name --device $dev" >&2
  if ! "$bin" bench "$name" --json --device "$dev" --python none "$@" \
      > "$file.json.tmp" 2> "$file.stderr"; then
    echo "bench/gpu.sh: 'monoscale bench $name --device $dev' failed:" >&2
    cat "$file.stderr" >&2
    rm -f "$file.json.tmp"
    exit 1
  fi
  mv "$file.json.tmp" "$file.json"
}

# The GPU, then the same machine's CPU for the ratio (once if the device is the CPU).
devices=("$device")
[ "$device" = cpu ] || devices+=(cpu)
for dev in "${devices[@]}"; do
  run nets "$dev" --peers none "${nets_size[@]}"
  run train "$dev" "${train_size[@]}"
done

# by_device NAME: {"DEVICE": its report, ...} for bench NAME.
by_device() {
  local sep=""
  printf '{'
  for dev in "${devices[@]}"; do
    printf '%s"%s": %s' "$sep" "$dev" "$(cat "$(stem "$1" "$dev").json")"
    sep=", "
  done
  printf '}'
}
printf '{"device": "%s",\n "nets": %s,\n "train": %s}\n' \
  "$device" "$(by_device nets)" "$(by_device train)" | tee "$out/report.json"
