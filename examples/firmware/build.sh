#!/usr/bin/env bash
# Builds the firmware examples as bootable images for QEMU boards and prints code size and RAM:
#   main.cpp        float decoder, Cortex-M4F (mps2-an386) and Cortex-M7 (mps2-an500), hardware
#                   single-precision FPU;
#   main_fixed.cpp  integer-only decoder (include/nemf/fixed_point.hpp), Cortex-M0 (microbit, 16 KB RAM),
#                   Cortex-M3 (mps2-an385) and Cortex-M4 built with -mfloat-abi=soft (mps2-an386); the
#                   script fails if the decode loop calls a soft-float routine.
# Each image links fw_runtime.cpp (vector table, startup, semihosting output) with mps2.ld or
# microbit.ld; run_qemu.sh runs them. NEMF_FW_FRAMES (default 8) is the number of frames each decodes;
# NEMF_FW_CXXFLAGS, when set, is added to every compile (e.g. -DNEMF_FW_ARENA_BYTES=N: main_fixed.cpp's RAM
# for the decode; -DNEMF_FORCE_SCALAR: the generic integer loops on the Cortex-M4).
# Debian: gcc-arm-none-eabi libstdc++-arm-none-eabi-newlib.
#   bash examples/firmware/build.sh [MODEL.nemf [FIXED_MODEL.nemf]]   (default: the committed small fixtures)
set -euo pipefail
cd "$(dirname "$0")/../.."
export PYTHONPATH="$PWD/tools/python${PYTHONPATH:+:$PYTHONPATH}"  # the nemf_tools package
model=${1:-tests/fixtures/small_v3.nemf}
fixed_model=${2:-tests/fixtures/small_v2_int8_fxpt.nemf}
out=build/firmware
mkdir -p "$out/deps"
# Only GLM on the include path: -I/usr/include would drag the host's libc headers in.
ln -sfn /usr/include/glm "$out/deps/glm"
/usr/bin/python3 -m nemf_tools.blob_to_c "$model" -o "$out/model_data.h"
/usr/bin/python3 -m nemf_tools.blob_to_c "$fixed_model" -o "$out/model_data_fixed.h"
fw=examples/firmware
common=(-std=c++17 -O2 -fno-exceptions -fno-rtti -ffunction-sections -fdata-sections -Wall -Wextra
        -DNEMF_FW_FRAMES="${NEMF_FW_FRAMES:-8}" ${NEMF_FW_CXXFLAGS:-} -Iinclude -isystem "$out/deps" -I"$out" -I"$fw"
        --specs=nosys.specs -nostartfiles -L"$fw" -Wl,--gc-sections "$fw/fw_runtime.cpp")
for cpu in m4 m7; do
  case $cpu in
    m4) flags=(-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -T mps2.ld) ;;
    m7) flags=(-mcpu=cortex-m7 -mthumb -mfpu=fpv5-sp-d16 -mfloat-abi=hard -T mps2.ld) ;;
  esac
  arm-none-eabi-g++ "${flags[@]}" "${common[@]}" examples/firmware/main.cpp -o "$out/nemf_firmware_$cpu.elf"
  echo "== Cortex-$cpu ($model): text = code + flash constants (model), data + bss = RAM"
  arm-none-eabi-size "$out/nemf_firmware_$cpu.elf"
done

for cpu in m0 m3 m4soft; do
  case $cpu in
    m0) flags=(-mcpu=cortex-m0 -mthumb -mfloat-abi=soft -T microbit.ld) ;;
    m3) flags=(-mcpu=cortex-m3 -mthumb -mfloat-abi=soft -T mps2.ld) ;;
    m4soft) flags=(-mcpu=cortex-m4 -mthumb -mfloat-abi=soft -T mps2.ld) ;;
  esac
  elf="$out/nemf_firmware_fixed_$cpu.elf"
  arm-none-eabi-g++ "${flags[@]}" "${common[@]}" examples/firmware/main_fixed.cpp -o "$elf"
  echo "== Cortex-$cpu, integer-only decoder ($fixed_model): text = code + flash constants (model), data + bss = RAM"
  arm-none-eabi-size "$elf"
  # The integer-only decoder (every function of nemf::fixed and of the integer kernels that was not
  # inlined, the per-frame decode pass among them) must not call the soft-float library (__aeabi_f*/d*).
  arm-none-eabi-objdump -d "$elf" | awk '/^[0-9a-f]+ <_ZN4nemf(5fixed|7kernels)/{keep=1} /^$/{keep=0} keep' > "$out/decode_heads_$cpu.s"
  if ! grep -q "decode_pass" "$out/decode_heads_$cpu.s"; then echo "the decode pass (nemf::fixed::detail::decode_pass) not found in $elf" >&2; exit 1; fi
  if grep -E "bl.*<__aeabi_(f|d|[a-z]*2f|[a-z]*2d)" "$out/decode_heads_$cpu.s"; then
    echo "the integer-only decode calls a soft-float routine (above)" >&2
    exit 1
  fi
  echo "   nemf::fixed: $(grep -c '^ ' "$out/decode_heads_$cpu.s") instructions in $(grep -c '^[0-9a-f]* <' "$out/decode_heads_$cpu.s") functions, no floating-point call"
  grep -o "bl.*<__aeabi_[a-z0-9]*>" "$out/decode_heads_$cpu.s" | sed 's/.*<//; s/>//' | sort -u | tr '\n' ' ' | sed 's/^/   runtime helpers called: /; s/$/\n/'

done
