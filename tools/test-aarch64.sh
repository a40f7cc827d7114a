#!/usr/bin/env bash
# monoscale-ops' tests (every kernel against its reference) built for AArch64 and run under
# qemu-user, on an x86-64 Debian machine: the ARM path (NEON clones of the kernels' loops,
# gemm's NEON kernels) checked without ARM hardware. Says nothing about ARM speed.
#
# Needs: rustup's aarch64-unknown-linux-gnu target, and Debian's qemu-user,
# gcc-aarch64-linux-gnu and libc6-dev-arm64-cross. `--install` adds them (root, apt).
# Extra arguments go to `cargo test` (for example a test name). docs/performance.md, "ARM".
set -euo pipefail
cd "$(dirname "$0")/.."
if [[ "${1:-}" == "--install" ]]; then
  shift
  rustup target add aarch64-unknown-linux-gnu
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q qemu-user gcc-aarch64-linux-gnu libc6-dev-arm64-cross
fi
for tool in qemu-aarch64 aarch64-linux-gnu-gcc; do
  command -v "$tool" >/dev/null || { echo "$tool not found: run $0 --install" >&2; exit 1; }
done
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER="qemu-aarch64 -L /usr/aarch64-linux-gnu"
cargo test --release --target aarch64-unknown-linux-gnu -p monoscale-ops "$@"
