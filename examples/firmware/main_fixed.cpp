// Integer-only nemf example for microcontrollers without an FPU (Cortex-M0+, or any core built with
// -mfloat-abi=soft): the model is a const array in flash with int8 weights and an FXPT section
// (nemf_tools.fixed), every byte of RAM is a static buffer, and the per-frame decode
// (nemf::fixed::decode_job, include/nemf/fixed_point.hpp) is integer arithmetic only.
// Built by examples/firmware/build.sh, which prints code size and RAM and lists any soft-float routine
// the decode loop would call (none), and by run_qemu.sh, which runs it under QEMU (fw_runtime.cpp) and on
// the host (fw_host.cpp) and compares the printed outputs ("out " lines) bit for bit.
#include <cstddef>
#include <cstdint>

#include "fw_io.h"
#include "nemf/fixed_point.hpp"
#include "model_data_fixed.h"  // generated: alignas(64) const unsigned char nemf_model_data[]; nemf_model_size

#ifndef NEMF_FW_FRAMES
#define NEMF_FW_FRAMES 30  // one second at the model's 30 fps
#endif

namespace {
// Sized for the bundled model; main() checks them against the model's own size functions.
alignas(8) std::int32_t binding_memory[512];
alignas(8) unsigned char workspace[1024];
std::int32_t local_head[256];
std::int32_t global_head[32];
}  // namespace

volatile std::uint32_t nemf_status = 0xFFFFFFFFu;
volatile std::int32_t nemf_checksum = 0;

int main() {
    nemf::model model;
    nemf::validate_options options;
    options.verify_finite = false;  // the integer path reads no float tensor; skip float compares on this core
    const nemf::result created = nemf::model::create(nemf_model_data, nemf_model_size, model, options);
    if (!created) {
        nemf_status = static_cast<std::uint32_t>(created.code);
        fw_write("create failed: ");
        fw_write(created.message);
        fw_write("\n");
        return 1;
    }
    const nemf::architecture& a = model.arch();
    if (!model.has_fixed_point() || nemf::fixed::binding_size_bytes(model) > sizeof(binding_memory) ||
        nemf::fixed::workspace_size_bytes(model) > sizeof(workspace) || a.local_out > 256 || a.global_out > 32 ||
        a.z_l_size > 256 || a.z_g_size > 256) {
        nemf_status = static_cast<std::uint32_t>(nemf::status::buffer_too_small);
        fw_write("the example's buffers are too small for this model\n");
        return 1;
    }
    // Latents at the model's latent exponent (stored with the motion, e.g. sampled on the desktop).
    std::int16_t z_l[256] = {}, z_g[256] = {};
    for (std::uint32_t i = 0; i < a.z_l_size; ++i) z_l[i] = static_cast<std::int16_t>((i * 389u) % 2048u) - 1024;
    for (std::uint32_t i = 0; i < a.z_g_size; ++i) z_g[i] = static_cast<std::int16_t>((i * 211u) % 2048u) - 1024;
    nemf::fixed::binding clip;
    const nemf::result bound = nemf::fixed::bind(model, z_l, a.z_l_size, z_g, a.z_g_size, binding_memory,
                                                 sizeof(binding_memory), clip);
    if (!bound) {
        nemf_status = static_cast<std::uint32_t>(bound.code);
        fw_write("bind failed\n");
        return 1;
    }
    std::int32_t sum = 0;
    nemf::fixed::decode_job job;  // one frame per run
    job.bindings = &clip;
    job.count = 1;
    job.workspace = workspace;
    job.workspace_bytes = sizeof(workspace);
    job.outputs.local_head = local_head;
    job.outputs.global_head = global_head;
    std::uint64_t ticks = 0;  // SysTick ticks spent in job.run() (0 on the host)
    for (std::int64_t frame = 0; frame < NEMF_FW_FRAMES; ++frame) {  // frames 0, 1, ... at the model's fps
        const std::int32_t t = nemf::fixed::frame_to_t(model, frame);
        job.t = &t;
        const std::uint64_t t0 = fw_ticks();
        const nemf::status s = job.run();
        ticks += fw_ticks() - t0;
        if (s != nemf::status::ok) {
            nemf_status = static_cast<std::uint32_t>(s);
            fw_write("decode failed\n");
            return 1;
        }
        sum ^= local_head[6] + global_head[0];
        fw_write("out frame ");
        fw::dec(static_cast<std::uint64_t>(frame));
        fw_write(" local ");
        for (std::uint32_t i = 0; i < a.local_out; ++i) fw::hex(static_cast<std::uint32_t>(local_head[i]));
        fw_write("global ");
        for (std::uint32_t i = 0; i < a.global_out; ++i) fw::hex(static_cast<std::uint32_t>(global_head[i]));
        fw_write("\n");
    }
    fw_write("decode ticks ");
    fw::dec(ticks);
    fw_write(" frames ");
    fw::dec(NEMF_FW_FRAMES);
    fw_write("\n");
    nemf_checksum = sum;
    nemf_status = 0;
    return 0;
}
