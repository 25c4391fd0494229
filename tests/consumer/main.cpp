// Loads a model, decodes one frame, prints the root-frame position of joint 15.
#include <cstdio>
#include <vector>

#include <nemf/nemf.hpp>

int main(int argc, char** argv) {
    if (argc != 2) return 2;
    std::FILE* f = std::fopen(argv[1], "rb");
    if (!f) return 3;
    std::vector<unsigned char> storage(1 << 20);
    const std::size_t n = std::fread(storage.data(), 1, storage.size(), f);
    std::fclose(f);
    nemf::model m;
    const nemf::result r = nemf::model::create(storage.data(), n, m);
    if (!r) {
        std::printf("error: %s\n", r.message);
        return 1;
    }
    std::vector<float> z_l(m.arch().z_l_size), z_g(m.arch().z_g_size), mem(nemf::binding_size_bytes(m) / 4);
    nemf::latent_binding b;
    if (!nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), mem.data(), mem.size() * 4, b)) return 1;
    std::vector<unsigned char> ws(nemf::workspace_size_bytes(m));
    std::vector<glm::vec3> pos(m.arch().num_joints);
    nemf::frame_outputs out;
    out.positions = pos.data();
    if (nemf::decode_frame(b, 0.0f, ws.data(), ws.size(), out) != nemf::status::ok) return 1;
    std::printf("joint 15 at (%.4f, %.4f, %.4f) m\n", pos[15].x, pos[15].y, pos[15].z);
    return 0;
}
