#!/usr/bin/env bash
# The main job, from a fresh clone: build nemf; with each shipped model (the CMU one, then the Bandai Namco
# one), reconstruct a held-out clip, score the validation clips, sample two new motions, in-between a
# 1-second gap (NeMF with the default recipe, and SLERP); with the CMU model also in-between the gap in one
# pass (models/default_direct.nemf, --method direct), interpolate between two clips and re-navigate a walk;
# draw them. Everything lands in demo_out/; the errors and the per-frame
# decode cost are printed.
set -euo pipefail
cd "$(dirname "$0")/.."
export PYTHONPATH="$PWD/tools/python${PYTHONPATH:+:$PYTHONPATH}"  # the nemf_tools package
source tools/deps.sh
nemf_install_deps "${NEMF_BASE_DEPS[@]}" python3-matplotlib

out=demo_out
data=../shared/data/mocap/cmu_mb
model=models/default.nemf
mkdir -p "$out"
if [ ! -d "$data" ]; then
  echo "demo: needs the CMU clips in $data (the shared folder beside the repository)" >&2
  exit 1
fi
echo "== building the nemf tool"
cmake -S . -B build/release -DCMAKE_BUILD_TYPE=Release > "$out/cmake.log"
cmake --build build/release -j "$(nproc)" --target nemf_cli >> "$out/cmake.log"
nemf=build/release/tools/nemf

echo "== the shipped model"
"$nemf" info "$model" | head -14
echo "== reconstructing 05_01 (a walk the model never saw) at 60 fps"
"$nemf" reconstruct "$model" "$data/05_01.bvh" -o "$out/05_01_reconstructed.bvh" --fps 60 --report "$out/05_01_report.json"
echo "== the 8 validation clips (never trained on), encode then decode at the model's 30 fps: the paper's reconstruction errors (MPE, MRE)"
mkdir -p "$out/validation/plain" "$out/validation/mirror_stride32"
for clip in $(/usr/bin/python3 -c 'import json; print(" ".join(json.load(open("models/default_train_report.json"))["validation_clips"]))'); do
  "$nemf" reconstruct "$model" "$data/$clip.bvh" -o "$out/validation/plain/$clip.bvh" \
    --report "$out/validation/plain/$clip.json" > /dev/null
  "$nemf" reconstruct "$model" "$data/$clip.bvh" -o "$out/validation/mirror_stride32/$clip.bvh" --mirror-average --stride 32 \
    --report "$out/validation/mirror_stride32/$clip.json" > /dev/null
done
/usr/bin/python3 -m nemf_tools.summary "$out"/validation/plain/*.json --label "plain: stride 64"
/usr/bin/python3 -m nemf_tools.summary "$out"/validation/mirror_stride32/*.json --label "--mirror-average --stride 32"
echo "   (the real-motion issue's goal: MPE <= 5 cm and MRE <= 8 deg)"
echo "== sampling two new motions (z from the blob's PRIO prior, docs/samples.md) and interpolating 05_01 -> 06_02"
"$nemf" sample "$model" -o "$out/sample_1.bvh" --seed 1 --fps 60
"$nemf" sample "$model" -o "$out/sample_2.bvh" --seed 2 --fps 60
"$nemf" interpolate "$model" "$data/05_01.bvh" "$data/06_02.bvh" -o "$out/interpolate_05_01_06_02.bvh" --steps 3
echo "== in-betweening a 1-second gap of 05_01 (frames 49..78 hidden): NeMF latent optimisation (the defaults: mirror"
echo "   image and three time shifts, 25 iterations each, feet locked) and SLERP"
"$nemf" inbetween "$model" "$data/05_01.bvh" -o "$out/05_01_inbetween_nemf.bvh" --gap 30 \
  --report "$out/05_01_inbetween_nemf.json"
"$nemf" inbetween "$model" "$data/05_01.bvh" -o "$out/05_01_inbetween_slerp.bvh" --gap 30 --method slerp \
  --report "$out/05_01_inbetween_slerp.json"
echo "== the same gap in one pass, no iterations: the in-betweening encoders of models/default_direct.nemf"
echo "   (--method direct: z from the observed frames, mirror image averaged in, feet locked)"
"$nemf" inbetween models/default_direct.nemf "$data/05_01.bvh" -o "$out/05_01_inbetween_direct.bvh" --gap 30 \
  --method direct --report "$out/05_01_inbetween_direct.json"
echo "== re-navigating the first 128 frames of 05_01 along a 4 m line, a circle of radius 1.5 m and a sine (defaults)"
for shape in "line --line 4" "circle --circle 1.5" "sine --sine 0.5,4"; do
  set -- $shape
  "$nemf" renavigate "$model" "$data/05_01.bvh" -o "$out/05_01_renavigate_$1.bvh" "$2" "$3" \
    --report "$out/05_01_renavigate_$1.json" --write-reference "$out/05_01_renavigate_reference.bvh"
done
echo "== pictures"
/usr/bin/python3 -m nemf_tools.plot "$data/05_01.bvh" "$out/05_01_reconstructed.bvh" -o "$out/05_01.png" \
  --labels "05_01 input,reconstruction (60 fps)" --seconds 4.9
/usr/bin/python3 -m nemf_tools.plot "$out/sample_1.bvh" "$out/sample_2.bvh" -o "$out/samples.png" --labels "sample 1,sample 2"
/usr/bin/python3 -m nemf_tools.plot "$out/05_01_inbetween_nemf.bvh" "$out/05_01_inbetween_slerp.bvh" \
  "$out/05_01_inbetween_direct.bvh" -o "$out/05_01_inbetween.png" \
  --labels "NeMF in-between (gap 30),SLERP in-between,NeMF direct (one pass)"
/usr/bin/python3 -m nemf_tools.plot "$out/05_01_renavigate_reference.bvh" "$out"/05_01_renavigate_{line,circle,sine}.bvh \
  -o "$out/05_01_renavigate.png" --labels "reference (05_01),line 4 m,circle r 1.5 m,sine 0.5 m / 4 m" \
  --paths ",$out/05_01_renavigate_line.json,$out/05_01_renavigate_circle.json,$out/05_01_renavigate_sine.json"
echo "== the Bandai Namco model (models/bandai.nemf, CC BY-NC 4.0: non-commercial use only, as its training data)"
bmodel=models/bandai.nemf
bdata=../shared/data/mocap/bandai
if [ -f "$bmodel" ] && [ -d "$bdata" ]; then
  bclip=dataset-1/dataset-1_walk_proud_001  # the "proud" style is held out of training
  "$nemf" info "$bmodel" | head -3
  echo "== reconstructing $bclip (a style the model never saw)"
  "$nemf" reconstruct "$bmodel" "$bdata/$bclip.bvh" -o "$out/bandai_walk_proud_reconstructed.bvh" --report "$out/bandai_walk_proud_report.json"
  echo "== the Bandai validation takes (never trained on), encode then decode"
  mkdir -p "$out/bandai_validation"
  # all 81 validation takes (the training report names the 51 of at least one window; reconstruct pads the others)
  for clip in $(/usr/bin/python3 -c 'from nemf_tools import train as t; print(" ".join(n for n in t.list_clips("'"$bdata"'") if t.is_validation(n, t.BANDAI_VALIDATION)))'); do
    "$nemf" reconstruct "$bmodel" "$bdata/$clip.bvh" -o "$out/bandai_validation/$(basename "$clip").bvh" \
      --report "$out/bandai_validation/$(basename "$clip").json" > /dev/null
  done
  /usr/bin/python3 -m nemf_tools.summary "$out"/bandai_validation/*.json --label "Bandai validation takes: stride 64"
  echo "== sampling two new motions"
  "$nemf" sample "$bmodel" -o "$out/bandai_sample_1.bvh" --seed 1
  "$nemf" sample "$bmodel" -o "$out/bandai_sample_2.bvh" --seed 2
  echo "== in-betweening a 1-second gap of $bclip: NeMF (defaults) and SLERP"
  "$nemf" inbetween "$bmodel" "$bdata/$bclip.bvh" -o "$out/bandai_inbetween_nemf.bvh" --gap 30 --report "$out/bandai_inbetween_nemf.json"
  "$nemf" inbetween "$bmodel" "$bdata/$bclip.bvh" -o "$out/bandai_inbetween_slerp.bvh" --gap 30 --method slerp \
    --report "$out/bandai_inbetween_slerp.json"
  echo "== the same gap in one pass, no iterations: the in-betweening encoders of models/bandai_direct.nemf"
  "$nemf" inbetween models/bandai_direct.nemf "$bdata/$bclip.bvh" -o "$out/bandai_inbetween_direct.bvh" --gap 30 \
    --method direct --report "$out/bandai_inbetween_direct.json"
  /usr/bin/python3 -m nemf_tools.plot "$bdata/$bclip.bvh" "$out/bandai_walk_proud_reconstructed.bvh" -o "$out/bandai_walk_proud.png" \
    --labels "walk (proud) input,reconstruction"
  /usr/bin/python3 -m nemf_tools.plot "$out/bandai_sample_1.bvh" "$out/bandai_sample_2.bvh" -o "$out/bandai_samples.png" \
    --labels "Bandai sample 1,Bandai sample 2"
  /usr/bin/python3 -m nemf_tools.plot "$out/bandai_inbetween_nemf.bvh" "$out/bandai_inbetween_slerp.bvh" \
    -o "$out/bandai_inbetween.png" --labels "NeMF in-between (gap 30),SLERP in-between"
  /usr/bin/python3 -m nemf_tools.plot "$out/bandai_inbetween_direct.bvh" "$out/bandai_inbetween_slerp.bvh" \
    -o "$out/bandai_inbetween_direct.png" --labels "one-pass in-between (gap 30),SLERP in-between"
else
  echo "   (skipped: needs $bmodel and $bdata)"
fi
echo "== results in $out/: 05_01_reconstructed.bvh, 05_01_report.json, validation/*/CLIP.{bvh,json}, sample_1.bvh, sample_2.bvh,"
echo "   interpolate_05_01_06_02.bvh, 05_01_inbetween_{nemf,slerp,direct}.{bvh,json}, 05_01_renavigate_{line,circle,sine}.{bvh,json},"
echo "   05_01.png, samples.png, 05_01_inbetween.png, 05_01_renavigate.png; bandai_*.{bvh,json,png}, bandai_validation/"
