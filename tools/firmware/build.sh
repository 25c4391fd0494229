#!/usr/bin/env bash
# Builds the firmware example for Cortex-M4F and Cortex-M7 and prints code size and RAM.
# Debian: gcc-arm-none-eabi libstdc++-arm-none-eabi-newlib.
#   bash tools/firmware/build.sh [MODEL.nemf]   (default: the committed small fixture)
set -euo pipefail
cd "$(dirname "$0")/../.."
model=${1:-tests/fixtures/small_v1.nemf}
out=build/firmware
mkdir -p "$out/deps"
# Only GLM on the include path: -I/usr/include would drag the host's libc headers in.
ln -sfn /usr/include/glm "$out/deps/glm"
/usr/bin/python3 tools/firmware/blob_to_c.py "$model" -o "$out/model_data.h"
common=(-std=c++17 -O2 -fno-exceptions -fno-rtti -ffunction-sections -fdata-sections -Wall -Wextra
        -Iinclude -isystem "$out/deps" -I"$out" --specs=nosys.specs -Wl,--gc-sections)
for cpu in m4 m7; do
  case $cpu in
    m4) flags=(-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard) ;;
    m7) flags=(-mcpu=cortex-m7 -mthumb -mfpu=fpv5-sp-d16 -mfloat-abi=hard) ;;
  esac
  arm-none-eabi-g++ "${flags[@]}" "${common[@]}" tools/firmware/main.cpp -o "$out/nemf_firmware_$cpu.elf"
  echo "== Cortex-$cpu ($model): text = code + flash constants (model), data + bss = RAM"
  arm-none-eabi-size "$out/nemf_firmware_$cpu.elf"
done
