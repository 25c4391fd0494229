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

// The RAM the decode gets: one static arena that main() divides by the model's own sizes (the binding,
// the one-frame workspace, the two heads' outputs and the two latents). The default, 4,096 bytes, holds
// the committed fixture tests/fixtures/small_v2_int8_fxpt.nemf (2,624 bytes) and keeps the image within the
// micro:bit's 16 KB. A model that needs more makes main() print the bytes it needs and exit with failure:
// the shipped model in int8 with its FXPT section (as benchmarks/cortex_m_dsp.sh makes it) needs 15,672
// bytes, and at 1.6 MB it fits only the MPS2 boards' 4 MB of code memory (build.sh's micro:bit link
// fails). -DNEMF_FW_ARENA_BYTES=N sets the arena; build.sh and run_qemu.sh add $NEMF_FW_CXXFLAGS to
// every build of the examples.
#ifndef NEMF_FW_ARENA_BYTES
#define NEMF_FW_ARENA_BYTES 4096
#endif

namespace {
alignas(8) unsigned char arena[NEMF_FW_ARENA_BYTES];
std::size_t arena_used = 0;
// `bytes` of the arena, 8-aligned; nullptr once the arena is full (arena_used still counts the bytes
// asked for, so that the message can say how many the model needs).
void* take(std::size_t bytes) {
    void* p = arena_used + bytes <= sizeof(arena) ? arena + arena_used : nullptr;
    arena_used += (bytes + 7) & ~std::size_t{7};
    return p;
}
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
    if (!model.has_fixed_point()) {
        nemf_status = static_cast<std::uint32_t>(nemf::status::bad_fixed_point);
        fw_write("the model has no FXPT section (nemf_tools.fixed)\n");
        return 1;
    }
    const nemf::architecture& a = model.arch();
    const std::size_t binding_bytes = nemf::fixed::binding_size_bytes(model);
    const std::size_t workspace_bytes = nemf::fixed::workspace_size_bytes(model);
    void* binding_memory = take(binding_bytes);
    void* workspace = take(workspace_bytes);
    auto* local_head = static_cast<std::int32_t*>(take(a.local_out * sizeof(std::int32_t)));
    auto* global_head = static_cast<std::int32_t*>(take(a.global_out * sizeof(std::int32_t)));
    auto* z_l = static_cast<std::int16_t*>(take(a.z_l_size * sizeof(std::int16_t)));
    auto* z_g = static_cast<std::int16_t*>(take(a.z_g_size * sizeof(std::int16_t)));
    if (arena_used > sizeof(arena)) {
        nemf_status = static_cast<std::uint32_t>(nemf::status::buffer_too_small);
        fw_write("this model needs ");
        fw::dec(arena_used);
        fw_write(" bytes of arena, the example has ");
        fw::dec(sizeof(arena));
        fw_write(" (NEMF_FW_ARENA_BYTES)\n");
        return 1;
    }
    // Latents at the model's latent exponent (stored with the motion, e.g. sampled on the desktop).
    for (std::uint32_t i = 0; i < a.z_l_size; ++i) z_l[i] = static_cast<std::int16_t>((i * 389u) % 2048u) - 1024;
    for (std::uint32_t i = 0; i < a.z_g_size; ++i) z_g[i] = static_cast<std::int16_t>((i * 211u) % 2048u) - 1024;
    nemf::fixed::binding clip;
    const nemf::result bound =
        nemf::fixed::bind(model, z_l, a.z_l_size, z_g, a.z_g_size, binding_memory, binding_bytes, clip);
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
    job.workspace_bytes = workspace_bytes;
    job.outputs.local_head = local_head;
    job.outputs.global_head = a.has_global_head() ? global_head : nullptr;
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
        sum ^= local_head[0] + (a.has_global_head() ? global_head[0] : 0);
        fw_write("out frame ");
        fw::dec(static_cast<std::uint64_t>(frame));
        fw_write(" local ");
        for (std::uint32_t i = 0; i < a.local_out; ++i) fw::hex(static_cast<std::uint32_t>(local_head[i]));
        fw_write("global ");
        for (std::uint32_t i = 0; i < a.global_out; ++i) fw::hex(static_cast<std::uint32_t>(global_head[i]));
        fw_write("\n");
    }
    fw::decode_ticks(ticks, NEMF_FW_FRAMES);
    nemf_checksum = sum;
    nemf_status = 0;
    return 0;
}
