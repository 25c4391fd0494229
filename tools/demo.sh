#!/usr/bin/env bash
# The main job: build nemf, make a checkpoint, convert it with the tool, inspect and decode it.
# Until a trained model ships in models/, the checkpoint is the paper-size generative decoder with
# seeded random weights, written by our PyTorch reference (the authors' weights are not available).
set -euo pipefail
cd "$(dirname "$0")/.."
source tools/deps.sh
nemf_install_deps "${NEMF_BASE_DEPS[@]}"

out=demo_out
mkdir -p "$out"
echo "== building the nemf tool"
cmake -S . -B build/release -DCMAKE_BUILD_TYPE=Release > "$out/cmake.log"
cmake --build build/release -j "$(nproc)" --target nemf_cli decode_bench >> "$out/cmake.log"
nemf=build/release/tools/nemf

echo "== writing a paper-size checkpoint (seeded random weights) with the PyTorch reference"
/usr/bin/python3 tools/make_golden.py --config paper --seed 1 --out-dir "$out" --name paper
echo "== converting it"
/usr/bin/python3 tools/nemf_convert.py "$out/paper.pth" -o "$out/paper.nemf"
echo "== nemf info"
"$nemf" info "$out/paper.nemf"
echo "== decoding 2 s at 60 fps"
/usr/bin/python3 -c "import json, random; random.seed(3); json.dump({'z_l': [random.gauss(0, 1) for _ in range(1024)], 'z_g': [random.gauss(0, 1) for _ in range(256)]}, open('$out/z.json', 'w'))"
"$nemf" decode "$out/paper.nemf" --z "$out/z.json" --fps 60 --seconds 2 -o "$out/decoded.json"
echo "== per-frame decode cost (scalar reference kernels, one core)"
build/release/benchmarks/decode_bench "$out/paper.nemf" 32 5
echo "== results in $out/: paper.nemf, decoded.json"
