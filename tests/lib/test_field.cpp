// Tests of include/nemf/field.hpp: golden comparisons against the PyTorch reference, bind/decode
// contracts, time mapping, thread sharing.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <thread>
#include <vector>

#include "nemf/nemf.hpp"
#include "test_support.hpp"
#include "decode_support.hpp"

using nemf_test::aligned_buffer;

namespace {

struct loaded_model {
    aligned_buffer bytes;
    nemf::model model;
    bool load(const std::string& path) {
        if (!nemf_test::read_file(path, bytes)) return false;
        const nemf::result r = nemf::model::create(bytes.data(), bytes.size(), model);
        if (!r) MESSAGE("model::create failed: " << r.message);
        return r.ok();
    }
};

struct decoder_memory {
    std::vector<float> binding;
    aligned_buffer workspace;
    explicit decoder_memory(const nemf::model& m)
        : binding(nemf::binding_size_bytes(m) / sizeof(float)), workspace(nemf::workspace_size_bytes(m)) {}
};

// Decodes every (z, t) of a golden file and reports the largest deviations from the reference.
void compare_with_golden(const char* label, const std::string& model_path, const std::string& golden_path) {
    loaded_model lm;
    REQUIRE_MESSAGE(lm.load(model_path), "cannot load " << model_path);
    nemf_test::golden g;
    REQUIRE_MESSAGE(nemf_test::read_golden(golden_path, g), "cannot read " << golden_path);
    const nemf::model& m = lm.model;
    const nemf::architecture& a = m.arch();
    REQUIRE(g.z_l_size == a.z_l_size);
    REQUIRE(g.z_g_size == a.z_g_size);
    REQUIRE(g.local_out == a.local_out);
    REQUIRE(g.global_out == a.global_out);
    REQUIRE(g.joints == a.num_joints);
    REQUIRE(m.has_skeleton());

    decoder_memory mem(m);
    std::vector<float> local(a.local_out), global(a.global_out);
    std::vector<glm::vec3> pos(a.num_joints);
    double max_head = 0.0, max_pos = 0.0, max_abs_head = 0.0;
    std::size_t frames = 0;
    for (const auto& c : g.cases) {
        nemf::latent_binding b;
        const nemf::result r = nemf::bind(m, c.z_l.data(), c.z_l.size(), c.z_g.data(), c.z_g.size(), mem.binding.data(),
                                          mem.binding.size() * sizeof(float), b);
        REQUIRE_MESSAGE(r.ok(), r.message);
        for (std::size_t i = 0; i < c.t.size(); ++i) {
            nemf::frame_outputs out;
            out.local_head = local.data();
            out.global_head = a.has_global_head() ? global.data() : nullptr;
            out.positions = pos.data();
            REQUIRE(nemf::decode_frame(b, c.t[i], mem.workspace.data(), mem.workspace.size(), out) == nemf::status::ok);
            for (std::uint32_t k = 0; k < a.local_out; ++k) {
                max_head = std::max(max_head, std::fabs(double(local[k]) - c.local[i * a.local_out + k]));
                max_abs_head = std::max(max_abs_head, std::fabs(double(c.local[i * a.local_out + k])));
            }
            for (std::uint32_t k = 0; k < a.global_out; ++k)
                max_head = std::max(max_head, std::fabs(double(global[k]) - c.global[i * a.global_out + k]));
            for (std::uint32_t j = 0; j < a.num_joints; ++j)
                for (int k = 0; k < 3; ++k)
                    max_pos = std::max(max_pos, std::fabs(double(pos[j][k]) - c.positions[(i * a.num_joints + j) * 3 + k]));
            ++frames;
        }
    }
    MESSAGE(std::string(label) << ": " << g.cases.size() << " latents, " << frames << " frames; max |6D head error| = " << max_head
                  << " (outputs up to " << max_abs_head << "), max |position error| = " << max_pos << " m");
    CHECK(frames >= 200);
    CHECK(max_head <= 1e-5);
    CHECK(max_pos <= 1e-5);
}

// A model and memory for the contract tests: the committed small fixture.
struct small_fixture {
    loaded_model lm;
    small_fixture() { REQUIRE(lm.load(nemf_test::fixture_path("small_v1.nemf"))); }
    const nemf::model& model() const { return lm.model; }
};

}  // namespace

TEST_CASE("golden small: committed format-v1 fixture matches the PyTorch reference") {
    compare_with_golden("small (hidden 32)", nemf_test::fixture_path("small_v1.nemf"), nemf_test::fixture_path("small_v1.golden"));
}

TEST_CASE("golden small: committed format-v3 fixture (latent columns apart) matches the PyTorch reference") {
    // The same network as small_v1 stored in the v3 layout: nemf_tools.golden --latent-columns apart writes a
    // golden byte-identical to small_v1.golden (tests/tools/python/test_convert.py checks it).
    compare_with_golden("small v3", nemf_test::fixture_path("small_v3.nemf"), nemf_test::fixture_path("small_v1.golden"));
}

TEST_CASE("format v3: every decode path gives the same bits as the v1 / v2 layout of the same weights") {
    // The kernels sum the same products in the same order whatever the row stride, so the layout must not
    // change a single bit: single frame, batched, characters, and the 8-bit dynamic path for int8.
    const char* pairs[2][2] = {{"small_v3.nemf", "small_v1.nemf"}, {"small_v3_int8.nemf", "small_v2_int8.nemf"}};
    for (const auto& pair : pairs) {
        CAPTURE(pair[0]);
        loaded_model m3, m1;
        REQUIRE(m3.load(nemf_test::fixture_path(pair[0])));
        REQUIRE(m1.load(nemf_test::fixture_path(pair[1])));
        const nemf::architecture& a = m1.model.arch();
        std::vector<float> z_l(a.z_l_size), z_g(a.z_g_size);
        for (std::uint32_t k = 0; k < a.z_l_size; ++k) z_l[k] = std::sin(0.7f * float(k) + 0.3f);
        for (std::uint32_t k = 0; k < a.z_g_size; ++k) z_g[k] = std::cos(1.3f * float(k));
        const std::size_t frames = 40;
        std::vector<float> t(frames);
        for (std::size_t f = 0; f < frames; ++f) t[f] = -1.2f + 0.061f * float(f);
        struct outputs {
            std::vector<float> binding, single, batch, dynamic;
        };
        auto run = [&](const nemf::model& m, outputs& o) {
            o.binding.resize(nemf::binding_size_bytes(m) / sizeof(float));
            nemf::latent_binding b;
            REQUIRE(nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), o.binding.data(),
                               o.binding.size() * sizeof(float), b).ok());
            const std::size_t w = a.local_out + a.global_out;
            o.single.resize(frames * w);
            o.batch.resize(frames * w);
            aligned_buffer ws1(nemf::workspace_size_bytes(m)), wsb(nemf::batch_workspace_size_bytes(m, frames));
            for (std::size_t f = 0; f < frames; ++f)
                REQUIRE(nemf_test::heads_one(b, t[f], ws1.data(), ws1.size(), o.single.data() + f * a.local_out,
                                           o.single.data() + frames * a.local_out + f * a.global_out) == nemf::status::ok);
            REQUIRE(nemf_test::heads_clip(b, t.data(), frames, wsb.data(), wsb.size(), o.batch.data(),
                                             o.batch.data() + frames * a.local_out) == nemf::status::ok);
            if (m.weight_precision() == nemf::dtype::i8) {
                nemf::decode_options opt;
                opt.activations = nemf::activation_arithmetic::dynamic_int8;
                o.dynamic.resize(frames * w);
                REQUIRE(nemf_test::heads_clip(b, t.data(), frames, wsb.data(), wsb.size(), o.dynamic.data(),
                                                 o.dynamic.data() + frames * a.local_out, opt) == nemf::status::ok);
            }
        };
        outputs o3, o1;
        run(m3.model, o3);
        run(m1.model, o1);
        CHECK(o3.binding == o1.binding);
        CHECK(o3.single == o1.single);
        CHECK(o3.batch == o1.batch);
        CHECK(o3.dynamic == o1.dynamic);
        CHECK(std::any_of(o1.single.begin(), o1.single.end(), [](float v) { return v != 0.0f; }));
    }
}

TEST_CASE("golden paper: 1024-wide generative decoder with seeded random weights") {
    compare_with_golden("paper generative", nemf_test::generated_path("paper.nemf"), nemf_test::generated_path("paper.golden"));
}

TEST_CASE("golden single motion: basic decoder with seeded random weights") {
    compare_with_golden("single motion", nemf_test::generated_path("basic.nemf"), nemf_test::generated_path("basic.golden"));
}

TEST_CASE("t mapping follows the authors' t = 2 k / clip_length - 1") {
    small_fixture f;
    const nemf::model& m = f.model();
    REQUIRE(m.arch().clip_length == 128);
    CHECK(nemf::frame_to_t(m, 0) == -1.0f);
    CHECK(nemf::frame_to_t(m, 127) == 0.984375f);
    CHECK(nemf::frame_to_t(m, 64) == 0.0f);
    CHECK(nemf::frame_to_t(m, 0.5) == doctest::Approx(-1.0 + 1.0 / 128.0));
    CHECK(nemf::seconds_to_t(m, 1.0) == doctest::Approx(30.0 / 64.0 - 1.0));
    CHECK(nemf::seconds_to_t(m, 128.0 / 30.0) == doctest::Approx(1.0));
}

TEST_CASE("bind checks its arguments") {
    small_fixture f;
    const nemf::model& m = f.model();
    const auto& a = m.arch();
    std::vector<float> z_l(a.z_l_size, 0.1f), z_g(a.z_g_size, -0.2f);
    std::vector<float> mem(nemf::binding_size_bytes(m) / sizeof(float));
    nemf::latent_binding b;
    CHECK(nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), mem.data(), mem.size() * 4, b).ok());
    CHECK(b.is_bound_to(m));

    nemf::result r = nemf::bind(m, z_l.data(), z_l.size() - 1, z_g.data(), z_g.size(), mem.data(), mem.size() * 4, b);
    CHECK(r.code == nemf::status::bad_latent_size);
    CHECK(std::string(r.message).find("z_l has") != std::string::npos);
    CHECK_FALSE(b.is_bound_to(m));
    r = nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), mem.data(), mem.size() * 4 - 4, b);
    CHECK(r.code == nemf::status::buffer_too_small);
    z_g[3] = std::nanf("");
    r = nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), mem.data(), mem.size() * 4, b);
    CHECK(r.code == nemf::status::non_finite_input);
    nemf::model invalid;
    r = nemf::bind(invalid, nullptr, 0, nullptr, 0, mem.data(), mem.size() * 4, b);
    CHECK(r.code == nemf::status::invalid_model);
}

TEST_CASE("decode_frame checks its arguments and honours the overrides") {
    small_fixture f;
    const nemf::model& m = f.model();
    const auto& a = m.arch();
    std::vector<float> z_l(a.z_l_size, 0.3f), z_g(a.z_g_size, 0.5f);
    std::vector<float> mem(nemf::binding_size_bytes(m) / sizeof(float));
    nemf::latent_binding b;
    REQUIRE(nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), mem.data(), mem.size() * 4, b).ok());
    aligned_buffer ws(nemf::workspace_size_bytes(m));

    std::vector<glm::mat3> rots(a.num_joints), local(a.num_joints);
    std::vector<glm::vec3> pos(a.num_joints);
    glm::mat3 root;
    nemf::frame_outputs out;
    out.joint_rotations = rots.data();
    out.local_rotations = local.data();
    out.positions = pos.data();
    out.root_orientation = &root;
    REQUIRE(nemf::decode_frame(b, 0.25f, ws.data(), ws.size(), out) == nemf::status::ok);

    // The authors' Architecture.decode: root forced to identity puts joint 0 at the origin; the hands copy the wrists.
    CHECK(pos[0] == glm::vec3(0.0f));
    CHECK(rots[0] == glm::mat3(1.0f));
    CHECK(rots[22] == rots[20]);
    CHECK(rots[23] == rots[21]);
    CHECK(local[22][0][0] == doctest::Approx(1.0f).epsilon(1e-5));
    // Rotations are orthonormal with det +1.
    for (const auto& r : rots) CHECK(glm::determinant(r) == doctest::Approx(1.0f).epsilon(1e-5));

    // Argument errors.
    CHECK(nemf::decode_frame(b, std::nanf(""), ws.data(), ws.size(), out) == nemf::status::non_finite_input);
    CHECK(nemf::decode_frame(b, INFINITY, ws.data(), ws.size(), out) == nemf::status::non_finite_input);
    CHECK(nemf::decode_frame(b, 0.0f, ws.data(), ws.size() - 128, out) == nemf::status::buffer_too_small);
    CHECK(nemf::decode_frame(b, 0.0f, nullptr, ws.size(), out) == nemf::status::null_argument);
    nemf::latent_binding unbound;
    CHECK(nemf::decode_frame(unbound, 0.0f, ws.data(), ws.size(), out) == nemf::status::binding_mismatch);
}

TEST_CASE("decode_job: validate() refuses every invalid job and run() writes nothing then") {
    small_fixture f;
    const nemf::model& m = f.model();
    const auto& a = m.arch();
    std::vector<float> z_l(a.z_l_size, 0.3f), z_g(a.z_g_size, 0.5f);
    std::vector<float> mem(nemf::binding_size_bytes(m) / sizeof(float)), mem2(mem.size());
    nemf::latent_binding b[2];
    REQUIRE(nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), mem.data(), mem.size() * 4, b[0]).ok());
    REQUIRE(nemf::bind(m, z_g.data(), 0, z_g.data(), z_g.size(), mem2.data(), mem2.size() * 4, b[1]).code ==
            nemf::status::bad_latent_size);
    REQUIRE(nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), mem2.data(), mem2.size() * 4, b[1]).ok());
    aligned_buffer ws(nemf::batch_workspace_size_bytes(m, 16));
    const float t[2] = {-0.5f, 0.25f};
    std::vector<glm::vec3> pos(2 * a.num_joints, glm::vec3(7.0f));
    nemf::decode_job good;
    good.bindings = b;
    good.t = t;
    good.count = 2;
    good.workspace = ws.data();
    good.workspace_bytes = ws.size();
    good.outputs.positions = pos.data();
    CHECK(good.validate() == nemf::status::ok);

    auto refused = [&](nemf::decode_job j, nemf::status expected) {
        std::fill(pos.begin(), pos.end(), glm::vec3(7.0f));
        CHECK(j.validate() == expected);
        CHECK(j.run() == expected);
        CHECK(std::all_of(pos.begin(), pos.end(), [](const glm::vec3& p) { return p == glm::vec3(7.0f); }));
    };
    nemf::decode_job j = good;
    j.bindings = nullptr;
    refused(j, nemf::status::null_argument);
    j = good;
    j.t = nullptr;
    refused(j, nemf::status::null_argument);
    j = good;
    j.workspace = nullptr;
    refused(j, nemf::status::null_argument);
    j = good;
    j.workspace_bytes = nemf::workspace_size_bytes(m) - 65;
    refused(j, nemf::status::buffer_too_small);
    j = good;
    const float bad_t[2] = {0.0f, std::nanf("")};
    j.t = bad_t;
    refused(j, nemf::status::non_finite_input);
    j = good;
    j.binding_count = 3;  // neither 1 nor count
    refused(j, nemf::status::bad_argument);
    j = good;
    j.options.activations = static_cast<nemf::activation_arithmetic>(7);
    refused(j, nemf::status::bad_argument);
    j = good;
    nemf::latent_binding unbound[2];
    j.bindings = unbound;
    refused(j, nemf::status::binding_mismatch);
    j = good;
    unbound[0] = b[0];
    j.bindings = unbound;
    j.binding_count = 2;  // the second character is not bound
    refused(j, nemf::status::binding_mismatch);
    j = good;
    glm::mat3 root[2];
    j.outputs.root_orientation = root;  // the small fixture predicts no root orientation
    if (a.find_segment(nemf::channel_meaning::root_orientation_6d) == nullptr) refused(j, nemf::status::bad_argument);
    j = good;
    std::vector<float> glob(2 * a.global_out + 1);
    j.outputs.global_head = glob.data();
    if (!a.has_global_head()) refused(j, nemf::status::bad_argument);

    // An empty job is valid and writes nothing.
    j = good;
    j.count = 0;
    refused(j, nemf::status::ok);

    // A job and its frames() halves give the same bits (the halves are one-frame passes here, as is a
    // one-frame job: compare with those).
    CHECK(good.run() == nemf::status::ok);
    const std::vector<glm::vec3> whole = pos;
    std::vector<glm::vec3> split(pos.size());
    nemf::decode_job g2 = good;
    g2.outputs.positions = split.data();
    g2.workspace_bytes = nemf::workspace_size_bytes(m);  // one frame per pass
    CHECK(g2.frames(0, 1).run() == nemf::status::ok);
    CHECK(g2.frames(1, 1).run() == nemf::status::ok);
    std::vector<glm::vec3> single(pos.size());
    for (std::size_t k = 0; k < 2; ++k) {
        nemf::frame_outputs o;
        o.positions = single.data() + k * a.num_joints;
        CHECK(nemf::decode_frame(b[0], t[k], ws.data(), ws.size(), o) == nemf::status::ok);
    }
    CHECK(split == single);
    for (std::size_t k = 0; k < pos.size(); ++k) CHECK(whole[k].x == doctest::Approx(single[k].x).epsilon(1e-5));
    // frames() outside the job is empty.
    CHECK(good.frames(2, 1).count == 0);
    CHECK(good.frames(1, 1).count == 1);
    // One binding per frame: frames() offsets the bindings too.
    nemf::decode_job crowd = good;
    crowd.binding_count = 2;
    crowd.bindings = b;
    const nemf::decode_job second = crowd.frames(1, 1);
    CHECK(second.bindings == b + 1);
    CHECK(second.t == t + 1);
    CHECK(second.outputs.positions == pos.data() + a.num_joints);
}

TEST_CASE("skipping the global head leaves the local head unchanged") {
    small_fixture f;
    const nemf::model& m = f.model();
    const auto& a = m.arch();
    std::vector<float> z_l(a.z_l_size, -0.4f), z_g(a.z_g_size, 0.9f);
    std::vector<float> mem(nemf::binding_size_bytes(m) / sizeof(float));
    nemf::latent_binding b;
    REQUIRE(nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), mem.data(), mem.size() * 4, b).ok());
    aligned_buffer ws(nemf::workspace_size_bytes(m));
    std::vector<float> l1(a.local_out), l2(a.local_out), g(a.global_out);
    REQUIRE(nemf_test::heads_one(b, 0.7f, ws.data(), ws.size(), l1.data(), g.data()) == nemf::status::ok);
    REQUIRE(nemf_test::heads_one(b, 0.7f, ws.data(), ws.size(), l2.data(), nullptr) == nemf::status::ok);
    CHECK(l1 == l2);
}

TEST_CASE("one model and one binding serve several threads, each with its own workspace") {
    small_fixture f;
    const nemf::model& m = f.model();
    const auto& a = m.arch();
    std::vector<float> z_l(a.z_l_size, 0.2f), z_g(a.z_g_size, 0.1f);
    std::vector<float> mem(nemf::binding_size_bytes(m) / sizeof(float));
    nemf::latent_binding b;
    REQUIRE(nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), mem.data(), mem.size() * 4, b).ok());
    const int frames = 64;
    std::vector<std::vector<float>> results(2, std::vector<float>(std::size_t(frames) * a.local_out));
    auto worker = [&](int id) {
        aligned_buffer ws(nemf::workspace_size_bytes(m));
        for (int i = 0; i < frames; ++i)
            nemf_test::heads_one(b, nemf::frame_to_t(m, i), ws.data(), ws.size(), results[id].data() + i * a.local_out, nullptr);
    };
    std::thread t0(worker, 0), t1(worker, 1);
    t0.join();
    t1.join();
    CHECK(results[0] == results[1]);
}
