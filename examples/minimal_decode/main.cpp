// Minimal decode: load a .nemf file, bind zero latents (the prior's mean), decode a few frames at
// 30 fps with decode_frame and print the root-relative position of one joint.
//   nemf_example_minimal MODEL.nemf
#include <cstdio>
#include <fstream>
#include <vector>

#include <nemf/nemf.hpp>

namespace {
struct alignas(64) cache_line {  // model::create needs 16-byte alignment; 64 keeps rows on cache lines
    unsigned char bytes[64];
};
}  // namespace

int main(int argc, char** argv) {
    if (argc != 2) {
        std::fprintf(stderr, "usage: %s MODEL.nemf\n", argv[0]);
        return 2;
    }
    std::ifstream file(argv[1], std::ios::binary | std::ios::ate);
    if (!file) {
        std::fprintf(stderr, "cannot open %s\n", argv[1]);
        return 2;
    }
    const std::size_t size = static_cast<std::size_t>(file.tellg());
    std::vector<cache_line> storage((size + sizeof(cache_line) - 1) / sizeof(cache_line));
    file.seekg(0);
    if (!file.read(reinterpret_cast<char*>(storage.data()), static_cast<std::streamsize>(size))) return 2;

    nemf::model model;  // a view of `storage`: the bytes must outlive it
    nemf::result r = nemf::model::create(storage.data()->bytes, size, model);
    if (!r) {
        std::fprintf(stderr, "bad model: %s (%s)\n", r.message, nemf::status_name(r.code));
        return 1;
    }
    const nemf::architecture& arch = model.arch();
    const unsigned joint = arch.num_joints - 1u;  // the last joint of the skeleton

    std::vector<float> z_l(arch.z_l_size, 0.0f), z_g(arch.z_g_size, 0.0f);
    std::vector<float> binding_mem(nemf::binding_size_bytes(model) / sizeof(float));
    nemf::latent_binding clip;
    r = nemf::bind(model, z_l.data(), z_l.size(), z_g.data(), z_g.size(), binding_mem.data(),
                   binding_mem.size() * sizeof(float), clip);
    if (!r) {
        std::fprintf(stderr, "bind: %s\n", r.message);
        return 1;
    }

    std::vector<unsigned char> workspace(nemf::workspace_size_bytes(model));
    std::vector<glm::vec3> positions(arch.num_joints);
    nemf::frame_outputs out;
    out.positions = positions.data();  // metres, root at the origin, body frame
    for (int frame = 0; frame < 5; ++frame) {
        const double seconds = frame / 30.0;
        const nemf::status s =
            nemf::decode_frame(clip, nemf::seconds_to_t(model, seconds), workspace.data(), workspace.size(), out);
        if (s != nemf::status::ok) {
            std::fprintf(stderr, "decode_frame: %s\n", nemf::status_name(s));
            return 1;
        }
        const glm::vec3& p = positions[joint];
        std::printf("t = %.4f s  joint %u at (%+.4f, %+.4f, %+.4f) m\n", seconds, joint, p.x, p.y, p.z);
    }
    return 0;
}
