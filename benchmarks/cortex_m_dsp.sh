#!/usr/bin/env bash
# Instructions per frame of the integer-only decoder on an emulated Cortex-M4 (qemu-system-arm
# -M mps2-an386 -icount shift=0: 1 ns of virtual time per instruction), for the shipped model in int8 with
# its FXPT section, decoder only, with the DSP kernels (smlad) and with the generic loops (NEMF_FORCE_SCALAR).
# The images are tests/lib/dsp_check.cpp (the test firmware_dsp) on the firmware examples' start-up
# (examples/firmware/fw_runtime.cpp, mps2.ld): they also check the kernels against an int64 loop and that
# both give the same heads. The SysTick ticks of each frame become instructions by the image's calibration
# line (ticks per 2,000,000 instructions, as examples/firmware/run_qemu.sh).
#   bash benchmarks/cortex_m_dsp.sh [MODEL.nemf]   (default: the shipped model, quantized here)
# Needs arm-none-eabi-g++, qemu-system-arm and /usr/bin/python3 with numpy.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
work="$root/build/cortex_m_dsp"
mkdir -p "$work"
export PYTHONPATH="$root/tools/python${PYTHONPATH:+:$PYTHONPATH}"
model=${1:-}
if [ -z "$model" ]; then
  model="$work/default_int8_fxpt_decoder.nemf"
  /usr/bin/python3 -m nemf_tools.quantize "$root/models/default.nemf" -o "$work/default_int8.nemf" --precision int8
  /usr/bin/python3 -m nemf_tools.fixed "$work/default_int8.nemf" -o "$work/default_int8_fxpt.nemf"
  /usr/bin/python3 -m nemf_tools.strip "$work/default_int8_fxpt.nemf" -o "$model"
fi
cmake -DSOURCE_DIR="$root" -DWORK_DIR="$work" -DMODEL="$model" -DPYTHON=/usr/bin/python3 \
      -DARM_CXX=arm-none-eabi-g++ -DQEMU=qemu-system-arm -DICOUNT_SHIFT=0 "-DIMAGES=m4_dsp;m4_generic" \
      -P "$root/tests/lib/run_dsp_check.cmake" > "$work/run.log" 2>&1 || { cat "$work/run.log"; exit 1; }
echo "model: $model ($(stat -c %s "$model") bytes)"
for image in m4_generic m4_dsp; do
  arm-none-eabi-size "$work/$image.elf" | tail -1 | awk -v i=$image '{printf "%-10s text %s bytes, ", i, $1}'
  # Frame 0 is timed like the others (the model is bound before the first frame).
  awk '/^calibration/ {per = 2000000 / $2} /^# frame/ {t = $5 * per; n++; sum += t; if (min == "" || t < min) min = t; if (t > max) max = t}
       END {printf "%d frames: %.0f instructions per frame (min %.0f, max %.0f)\n", n, sum / n, min, max}' "$work/$image.txt"
done
grep "^= " "$work/m4_dsp.txt"
