// Firmware-style nemf example for Cortex-M4F/M7: the model is a const array in flash, every byte of
// RAM the decoder uses is a static buffer, no heap, no exceptions, no RTTI, no file system.
// Built by examples/firmware/build.sh, which prints code size and RAM, and by run_qemu.sh, which runs it
// under QEMU (fw_runtime.cpp) and on the host (fw_host.cpp) and compares the printed outputs ("out "
// lines: the f32 bit patterns in hex).
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "fw_io.h"
#include "nemf/nemf.hpp"
#include "model_data.h"  // generated: alignas(64) const unsigned char nemf_model_data[]; nemf_model_size

#ifndef NEMF_FW_FRAMES
#define NEMF_FW_FRAMES 30  // one second at the model's 30 fps
#endif

namespace {
// Sized for the bundled model; main() checks them against the model's own size functions.
alignas(64) float binding_memory[4096];
alignas(64) unsigned char workspace[16384];
glm::vec3 positions[64];
glm::quat rotations[64];

std::uint32_t bits(float f) {
    std::uint32_t u;
    std::memcpy(&u, &f, sizeof u);
    return u;
}
}  // namespace

// Results land here so the decoder cannot be optimised away; a debugger (or the test harness) reads them.
volatile std::uint32_t nemf_status = 0xFFFFFFFFu;
volatile float nemf_checksum = 0.0f;

int main() {
    nemf::model model;
    const nemf::result created = nemf::model::create(nemf_model_data, nemf_model_size, model);
    if (!created) {
        nemf_status = static_cast<std::uint32_t>(created.code);
        fw_write("create failed: ");
        fw_write(created.message);
        fw_write("\n");
        return 1;
    }
    const nemf::architecture& a = model.arch();
    if (nemf::binding_size_bytes(model) > sizeof(binding_memory) || nemf::workspace_size_bytes(model) > sizeof(workspace) ||
        a.num_joints > 64 || a.z_l_size > 256 || a.z_g_size > 256) {
        nemf_status = static_cast<std::uint32_t>(nemf::status::buffer_too_small);
        fw_write("the example's buffers are too small for this model\n");
        return 1;
    }
    float z_l[256] = {}, z_g[256] = {};
    for (std::uint32_t i = 0; i < a.z_l_size; ++i) z_l[i] = 0.01f * static_cast<float>(i);
    nemf::latent_binding clip;
    const nemf::result bound =
        nemf::bind(model, z_l, a.z_l_size, z_g, a.z_g_size, binding_memory, sizeof(binding_memory), clip);
    if (!bound) {
        nemf_status = static_cast<std::uint32_t>(bound.code);
        fw_write("bind failed\n");
        return 1;
    }
    nemf::frame_outputs out;
    out.positions = positions;
    out.local_quaternions = rotations;
    float sum = 0.0f;
    std::uint64_t ticks = 0;  // SysTick ticks spent in decode_frame (0 on the host)
    for (int frame = 0; frame < NEMF_FW_FRAMES; ++frame) {  // frames 0, 1, ... at 30 fps
        const float t = nemf::seconds_to_t(model, frame / 30.0);
        const std::uint64_t t0 = fw_ticks();
        const nemf::status s = nemf::decode_frame(clip, t, workspace, sizeof(workspace), out);
        ticks += fw_ticks() - t0;
        if (s != nemf::status::ok) {
            nemf_status = static_cast<std::uint32_t>(s);
            fw_write("decode failed\n");
            return 1;
        }
        sum += positions[a.num_joints - 1].y + rotations[1].w;
        fw_write("out frame ");
        fw::dec(static_cast<std::uint64_t>(frame));
        fw_write(" positions ");
        for (std::uint32_t j = 0; j < a.num_joints; ++j)
            for (int k = 0; k < 3; ++k) fw::hex(bits(positions[j][k]));
        fw_write("rotations ");
        for (std::uint32_t j = 0; j < a.num_joints; ++j)
            for (int k = 0; k < 4; ++k) fw::hex(bits(rotations[j][k]));
        fw_write("\n");
    }
    fw::decode_ticks(ticks, NEMF_FW_FRAMES);
    nemf_checksum = sum;
    nemf_status = 0;
    return 0;
}
