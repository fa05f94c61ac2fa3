#!/usr/bin/env bash
# The real-GPU figures in one short run, for a machine lent for a few minutes: the adapter, the
# bench tables (every kernel family at GA-Net-deep's KITTI shapes, whole models, streaming GA-Net-1)
# and the built-in model's Aloe figures on the GPU beside the native CPU backend's (they must agree).
#
# From the repository root, with a release build (`cargo build --release`) and, on a machine whose
# system lacks the Vulkan loader, its .deb files in .gl/ (unpacked into / first):
#
#     bash scripts/gpu_figures.sh OUT_DIR
set -uo pipefail
out="${1:-gpu-figures}"
mkdir -p "$out"
if compgen -G ".gl/*.deb" >/dev/null; then
    for f in .gl/*.deb; do dpkg -x "$f" /; done
    ldconfig
fi
icd=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
[ -f "$icd" ] && export VK_DRIVER_FILES="$icd"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp/xdg}"
mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"
bin=target/release/gastereo
nvidia-smi --query-gpu=name,memory.total,clocks.max.sm --format=csv 2>&1 | tee "$out/gpu.txt"
"$bin" devices 2>&1 | tee "$out/devices.txt"
list=assets/middlebury2006-aloe/half/list.txt
for device in gpu cpu; do
    "$bin" eval --data "$list" --device "$device" 2>&1 | tail -2 | tee -a "$out/aloe.txt"
done
timeout 300 "$bin" bench --models --stream --json "$out/bench.json" 2>&1 | tee "$out/bench.txt"
