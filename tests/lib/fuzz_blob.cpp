// libFuzzer target: any byte string through model::create (with and without the checksum, which
// would otherwise stop almost every mutation) and, when accepted, bind + decode of a few frames, with
// the float decoder (single frames, batched, batched with 8-bit dynamic activations) and, when the blob has
// an FXPT section, the integer-only one; and the encoders the blob has (encode resolves their ops from the
// blob bytes), when their buffers are small.
// ASan/UBSan turn any out-of-bounds read or undefined behaviour into a crash the fuzzer reports.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <vector>

#include "nemf/nemf.hpp"
#include "decode_support.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    // Exactly `size` bytes at a 64-aligned address, so ASan sees every read past the end.
    std::vector<unsigned char> storage(size + 64);
    auto* p = static_cast<unsigned char*>(nemf::align_up(storage.data()));
    if (size) std::memcpy(p, data, size);
    std::vector<unsigned char> exact(p, p + size);  // tight copy: reads beyond size hit the redzone
    unsigned char* bytes = exact.data();
    if (reinterpret_cast<std::uintptr_t>(bytes) % 16 != 0) bytes = p;

    nemf::model m;
    nemf::model::create(bytes, size, m);
    nemf::validate_options o;
    o.verify_checksum = false;
    if (!nemf::model::create(bytes, size, m, o).ok()) return 0;

    for (nemf::encoder_id id : {nemf::encoder_id::local, nemf::encoder_id::global}) {
        const nemf::encoder_program& e = m.encoder(id);
        const std::size_t n = std::size_t{e.input_channels} * e.input_frames;
        const std::size_t wsn = nemf::encoder_workspace_size_bytes(m, id);
        if (!e.present || n > (1u << 16) || wsn > (std::size_t{1} << 22)) continue;
        std::vector<float> x(n, 0.25f), mu(e.output_size);
        std::vector<unsigned char> ews(wsn);
        nemf::encode(m, id, x.data(), x.size(), ews.data(), ews.size(), mu.data());
    }
    const auto& a = m.arch();
    if (m.has_fixed_point()) {
        std::vector<std::int16_t> zq_l(a.z_l_size, 3000), zq_g(a.z_g_size, -32768);
        std::vector<std::int32_t> fmem(nemf::fixed::binding_size_bytes(m) / 4 + 1);
        std::vector<unsigned char> fws(nemf::fixed::workspace_size_bytes(m));
        std::vector<std::int32_t> fl(a.local_out), fg(a.global_out + 1);
        nemf::fixed::binding fb;
        if (nemf::fixed::bind(m, zq_l.data(), zq_l.size(), zq_g.data(), zq_g.size(), fmem.data(), fmem.size() * 4, fb))
            for (std::int32_t t : {-(1 << 24), 12345, 0x7FFFFFFF})
                nemf_test::fixed_heads_one(fb, t, fws.data(), fws.size(), fl.data(), fg.data());
    }
    std::vector<float> z_l(a.z_l_size, 0.5f), z_g(a.z_g_size, -0.5f);
    std::vector<float> mem(nemf::binding_size_bytes(m) / sizeof(float));
    nemf::latent_binding b;
    if (!nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), mem.data(), mem.size() * 4, b)) return 0;
    std::vector<unsigned char> ws(nemf::workspace_size_bytes(m));
    std::vector<float> local(a.local_out), global(a.global_out);
    std::vector<glm::vec3> pos(a.num_joints);
    std::vector<glm::quat> q(a.num_joints);
    glm::mat3 root;
    nemf::frame_outputs out;
    out.local_head = local.data();
    out.global_head = a.has_global_head() ? global.data() : nullptr;
    if (m.has_skeleton()) {
        out.positions = pos.data();
        out.local_quaternions = q.data();
    }
    if (a.find_segment(nemf::channel_meaning::root_orientation_6d)) out.root_orientation = &root;
    for (float t : {-1.0f, 0.25f, 3.0f}) nemf::decode_frame(b, t, ws.data(), ws.size(), out);
    // The batched pass, float and 8-bit dynamic activations (one pass of 16 lanes for 3 frames).
    const float ts[3] = {-1.0f, 0.25f, 3.0f};
    std::vector<unsigned char> wsb(nemf::batch_workspace_size_bytes(m, 16));
    std::vector<float> lb(3 * std::size_t{a.local_out}), gb(3 * std::size_t{a.global_out});
    float* gp = a.has_global_head() ? gb.data() : nullptr;
    nemf_test::heads_clip(b, ts, 3, wsb.data(), wsb.size(), lb.data(), gp);
    nemf::decode_options dyn;
    dyn.activations = nemf::activation_arithmetic::dynamic_int8;
    nemf_test::heads_clip(b, ts, 3, wsb.data(), wsb.size(), lb.data(), gp, dyn);
    return 0;
}
