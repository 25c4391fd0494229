#!/usr/bin/env bash
# Builds the firmware examples (build.sh) and boots each under qemu-system-arm, then compares its outputs
# with the same example built for the host:
#   microbit    Cortex-M0, 16 KB RAM   main_fixed.cpp (integer path)  must be bit-identical to the host
#   mps2-an385  Cortex-M3              main_fixed.cpp                 bit-identical
#   mps2-an386  Cortex-M4 (soft float) main_fixed.cpp (DSP kernels)   bit-identical
#   mps2-an386  Cortex-M4F             main.cpp (float path)          within NEMF_FW_FLOAT_TOL of the host
#   mps2-an500  Cortex-M7              main.cpp                       within NEMF_FW_FLOAT_TOL
# and prints, per target, one line that starts with "nemf-fw:": code (text less the model), flash
# (text + data), RAM (data + bss + the peak stack, measured by painting: fw_runtime.cpp), and
# instructions per decoded frame (QEMU -icount shift=0: 1 ns of virtual time per instruction; the
# firmware's SysTick ticks are turned into instructions by its calibration loop of 2,000,000).
# The integer example must fit 16 KB of RAM, stack included (it runs on the 16 KB microbit; the script
# checks the figure on every integer target).
# NEMF_FW_CXXFLAGS (build.sh) is added to the target and the host builds alike.
# Every QEMU run is under `timeout` (NEMF_QEMU_TIMEOUT s, default 60): a board that locks up or never
# exits is reported as a failure. Exit status 0 only when every target booted, finished and matched.
# Debian: qemu-system-arm gcc-arm-none-eabi libstdc++-arm-none-eabi-newlib g++.
#   bash examples/firmware/run_qemu.sh [MODEL.nemf [FIXED_MODEL.nemf]]
set -euo pipefail
cd "$(dirname "$0")/../.."
model=${1:-tests/fixtures/small_v3.nemf}
fixed_model=${2:-tests/fixtures/small_v2_int8_fxpt.nemf}
export NEMF_FW_FRAMES=${NEMF_FW_FRAMES:-8}
limit=${NEMF_QEMU_TIMEOUT:-60}
tol=${NEMF_FW_FLOAT_TOL:-1e-5}
out=build/firmware
fw=examples/firmware

bash "$fw/build.sh" "$model" "$fixed_model"
host=(-std=c++17 -O2 -DNEMF_FW_FRAMES="$NEMF_FW_FRAMES" ${NEMF_FW_CXXFLAGS:-} -Iinclude -I"$out" -I"$fw")
g++ "${host[@]}" "$fw/main_fixed.cpp" "$fw/fw_host.cpp" -o "$out/host_fixed"
g++ "${host[@]}" "$fw/main.cpp" "$fw/fw_host.cpp" -o "$out/host_float"
"$out/host_fixed" > "$out/host_fixed.txt"
"$out/host_float" > "$out/host_float.txt"

failures=0
fail() { echo "FAIL $*" >&2; failures=$((failures + 1)); }
# target  board  cpu  path  model
targets=(
  "m0 microbit cortex-m0 int $fixed_model"
  "m3 mps2-an385 cortex-m3 int $fixed_model"
  "m4soft mps2-an386 cortex-m4 int $fixed_model"
  "m4 mps2-an386 cortex-m4 float $model"
  "m7 mps2-an500 cortex-m7 float $model"
)
for t in "${targets[@]}"; do
  read -r name board cpu path blob <<< "$t"
  if [ "$path" = int ]; then elf="$out/nemf_firmware_fixed_$name.elf"; ref="$out/host_fixed.txt"
  else elf="$out/nemf_firmware_$name.elf"; ref="$out/host_float.txt"; fi
  log="$out/qemu_$name.txt"
  echo "== $name: $board ($cpu), $path path, $(basename "$blob")"
  rc=0
  timeout "$limit" qemu-system-arm -M "$board" -cpu "$cpu" -nographic -monitor none -serial none \
    -semihosting-config enable=on,target=native -icount shift=0 -kernel "$elf" > "$log" 2>&1 || rc=$?
  if [ "$rc" -eq 124 ]; then fail "$name: $board did not finish within $limit s (locked up or hung)"; continue; fi
  if [ "$rc" -ne 0 ] || ! grep -q '^exit ok$' "$log"; then
    fail "$name: $board exited with status $rc; the run's last lines:"; tail -n 8 "$log" | cut -c1-200 >&2; continue
  fi
  calib=$(sed -n 's/^calibration \([0-9]*\) ticks per 2000000 instructions$/\1/p' "$log")
  ticks=$(sed -n 's/^decode ticks \([0-9]*\) frames [0-9]*$/\1/p' "$log")
  stack=$(sed -n 's/^stack peak \([0-9]*\)bytes of .*/\1/p' "$log")
  if [ -z "$calib" ] || [ "$calib" -eq 0 ] || [ -z "$ticks" ] || [ -z "$stack" ]; then
    fail "$name: the run did not print its calibration, decode ticks and peak stack"; continue
  fi
  read -r text data bss < <(arm-none-eabi-size "$elf" | awk 'NR == 2 {print $1, $2, $3}')
  blob_bytes=$(stat -c %s "$blob")
  if [ "$path" = int ]; then
    if cmp -s <(grep '^out ' "$log") <(grep '^out ' "$ref"); then match="bit-identical to the host"
    else fail "$name: integer outputs differ from the host's"; diff <(grep '^out ' "$log") <(grep '^out ' "$ref") | head -c 600 >&2; match="DIFFERENT"; fi
  else
    if match=$(/usr/bin/python3 - "$log" "$ref" "$tol" <<'PY'
import struct, sys
def values(path):
    v = []
    for line in open(path):
        if line.startswith("out "):
            v += [struct.unpack("<f", bytes.fromhex(w)[::-1])[0] for w in line.split()[3:] if len(w) == 8]
    return v
a, b, tol = values(sys.argv[1]), values(sys.argv[2]), float(sys.argv[3])
if len(a) != len(b) or not a:
    print(f"{len(a)} values against the host's {len(b)}"); sys.exit(1)
worst = max(abs(x - y) for x, y in zip(a, b))
same = sum(1 for x, y in zip(a, b) if struct.pack("<f", x) == struct.pack("<f", y))
print(f"max |target - host| = {worst:.3g} over {len(a)} values ({same} bit-identical), tolerance {tol:g}")
sys.exit(0 if worst <= tol else 1)
PY
    ); then :; else fail "$name: float outputs: $match"; fi
  fi
  ram=$((data + bss + stack))
  if [ "$path" = int ] && [ "$ram" -gt 16384 ]; then fail "$name: the integer example needs $ram bytes of RAM, over 16 KB"; fi
  ipf=$(( (ticks * 2000000 + calib * NEMF_FW_FRAMES / 2) / (calib * NEMF_FW_FRAMES) ))
  echo "nemf-fw: target=$name board=$board cpu=$cpu path=$path model=$(basename "$blob") code=$((text - blob_bytes)) flash=$((text + data)) ram=$ram data_bss=$((data + bss)) stack_peak=$stack instructions_per_frame=$ipf frames=$NEMF_FW_FRAMES outputs: $match"
done
# The fault path: an image that reads an unmapped address must report the fault and exit with failure.
for t in "cortex-m0 microbit.ld microbit" "cortex-m3 mps2.ld mps2-an385"; do
  read -r cpu ld board <<< "$t"
  arm-none-eabi-g++ -mcpu="$cpu" -mthumb -O2 -std=c++17 -fno-exceptions -fno-rtti --specs=nosys.specs -nostartfiles \
    -L"$fw" -T "$ld" -I"$fw" "$fw/fw_runtime.cpp" "$fw/fault_test.cpp" -o "$out/fault_test_$board.elf"
  rc=0
  timeout "$limit" qemu-system-arm -M "$board" -nographic -monitor none -serial none \
    -semihosting-config enable=on,target=native -kernel "$out/fault_test_$board.elf" > "$out/qemu_fault_$board.txt" 2>&1 || rc=$?
  if [ "$rc" -eq 1 ] && grep -q '^FAULT exception 3 pc ' "$out/qemu_fault_$board.txt"; then
    echo "fault check: $board reported the fault ($(grep '^FAULT' "$out/qemu_fault_$board.txt")) and exited with status 1"
  else fail "fault check: $board (status $rc) did not report its fault"; fi
done
if [ "$failures" -ne 0 ]; then echo "run_qemu.sh: $failures target(s) failed" >&2; exit 1; fi
echo "run_qemu.sh: every target booted, finished and matched the host"
