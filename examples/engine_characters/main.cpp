// Engine-style decode: many characters, each with its own latent (its own clip), advanced one tick at a
// time. Every tick decodes one pose per character in one nemf::decode_job (one binding per frame), split
// over two threads with decode_job::frames, each thread with its own workspace; a game loop would do the
// same from its job system. It then checks that the split job gave the same bits as one whole job with
// the same pass sizes, and prints one joint of character 0 per tick.
//   nemf_example_engine MODEL.nemf [CHARACTERS]
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <thread>
#include <vector>

#include <nemf/nemf.hpp>

namespace {
struct alignas(64) cache_line {
    unsigned char bytes[64];
};
}  // namespace

int main(int argc, char** argv) {
    if (argc < 2 || argc > 3) {
        std::fprintf(stderr, "usage: %s MODEL.nemf [CHARACTERS]\n", argv[0]);
        return 2;
    }
    const std::size_t characters = argc == 3 ? std::strtoul(argv[2], nullptr, 10) : 32;
    if (characters < 2 || characters > 4096) {
        std::fprintf(stderr, "CHARACTERS must be 2..4096\n");
        return 2;
    }
    std::ifstream file(argv[1], std::ios::binary | std::ios::ate);
    if (!file) return std::fprintf(stderr, "cannot open %s\n", argv[1]), 2;
    const std::size_t size = static_cast<std::size_t>(file.tellg());
    std::vector<cache_line> storage((size + sizeof(cache_line) - 1) / sizeof(cache_line));
    file.seekg(0);
    if (!file.read(reinterpret_cast<char*>(storage.data()), static_cast<std::streamsize>(size))) return 2;
    nemf::model model;
    nemf::result r = nemf::model::create(storage.data()->bytes, size, model);
    if (!r) return std::fprintf(stderr, "bad model: %s\n", r.message), 1;
    const nemf::architecture& arch = model.arch();
    if (!model.has_skeleton()) return std::fprintf(stderr, "the model has no skeleton\n"), 1;

    // One binding per character: its latents (here a deterministic spread around the prior's mean; an
    // engine takes them from the encoder or from sampling).
    const std::size_t binding_floats = nemf::binding_size_bytes(model) / sizeof(float);
    std::vector<float> binding_mem(characters * binding_floats);
    std::vector<nemf::latent_binding> bindings(characters);
    std::vector<float> z_l(arch.z_l_size), z_g(arch.z_g_size);
    for (std::size_t c = 0; c < characters; ++c) {
        for (std::size_t k = 0; k < z_l.size(); ++k) z_l[k] = 0.5f * float((c * 7 + k * 3) % 11) / 11.0f - 0.25f;
        for (std::size_t k = 0; k < z_g.size(); ++k) z_g[k] = 0.5f * float((c * 5 + k) % 7) / 7.0f - 0.25f;
        r = nemf::bind(model, z_l.data(), z_l.size(), z_g.data(), z_g.size(), &binding_mem[c * binding_floats],
                       binding_floats * sizeof(float), bindings[c]);
        if (!r) return std::fprintf(stderr, "bind: %s\n", r.message), 1;
    }

    // Per tick: one t per character (each character is at its own phase of its clip).
    const std::size_t half = characters / 2;
    std::vector<float> t(characters);
    std::vector<glm::quat> rotations(characters * arch.num_joints);  // w >= 0, parent-relative
    std::vector<glm::vec3> positions(characters * arch.num_joints);  // metres, root at origin, body frame
    std::vector<glm::vec3> check(characters * arch.num_joints);
    std::vector<unsigned char> ws[2] = {std::vector<unsigned char>(nemf::batch_workspace_size_bytes(model, half)),
                                        std::vector<unsigned char>(nemf::batch_workspace_size_bytes(model, half))};
    nemf::decode_job job;
    job.bindings = bindings.data();
    job.binding_count = characters;
    job.t = t.data();
    job.count = characters;
    job.outputs.local_quaternions = rotations.data();
    job.outputs.positions = positions.data();

    const unsigned last = arch.num_joints - 1u;  // the last joint of the skeleton
    for (int tick = 0; tick < 4; ++tick) {
        for (std::size_t c = 0; c < characters; ++c)
            t[c] = nemf::seconds_to_t(model, (tick + double(c % 30)) / arch.fps);
        nemf::status status[2] = {nemf::status::ok, nemf::status::ok};
        auto work = [&](int id) {
            nemf::decode_job part = id == 0 ? job.frames(0, half) : job.frames(half, characters - half);
            part.workspace = ws[id].data();
            part.workspace_bytes = ws[id].size();
            status[id] = part.run();
        };
        std::thread other(work, 1);
        work(0);
        other.join();
        for (nemf::status s : status)
            if (s != nemf::status::ok) return std::fprintf(stderr, "decode: %s\n", nemf::status_name(s)), 1;

        // The same frames as two whole jobs on one thread: identical bits (a frame never depends on the
        // other frames of its pass).
        for (int id = 0; id < 2; ++id) {
            nemf::decode_job part = id == 0 ? job.frames(0, half) : job.frames(half, characters - half);
            part.workspace = ws[0].data();
            part.workspace_bytes = ws[0].size();
            part.outputs.local_quaternions = nullptr;
            part.outputs.positions = check.data() + (id == 0 ? 0 : half * arch.num_joints);
            if (part.run() != nemf::status::ok) return 1;
        }
        if (std::memcmp(check.data(), positions.data(), check.size() * sizeof(glm::vec3)) != 0)
            return std::fprintf(stderr, "threads changed the result\n"), 1;
        const glm::quat& q = rotations[1];  // character 0, joint 1
        std::printf("tick %d: %zu characters, character 0 joint 1 rotation (w %.4f, x %.4f, y %.4f, z %.4f), "
                    "joint %u at (%+.4f, %+.4f, %+.4f) m\n",
                    tick, characters, q.w, q.x, q.y, q.z, last, positions[last].x, positions[last].y, positions[last].z);
    }
    return 0;
}
