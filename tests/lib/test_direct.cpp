// Tests of nemf::direct_latents (include/nemf/inbetween.hpp, the in-betweening encoders LENM / GENM of
// weights_format.md §13): against the PyTorch module (nemf_tools.direct) on a CMU window, and every refusal.
//
// The model and the golden are made at test time (tests/lib/inbetween_tests.cmake): NEMF_DIRECT_WORK names a
// folder holding model.nemf (nemf_tools.direct on models/default.nemf, a few iterations at a high learning
// rate so that the mask channel's weights are far from zero) and golden_gap.bin / golden_every.bin
// (nemf_tools.direct --golden: a window of 05_01, its mask and the PyTorch z).
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "nemf/nemf.hpp"
#include "nemf/inbetween.hpp"
#include "pose_clip.hpp"
#include "test_support.hpp"

namespace {

std::string work_dir() {
    const char* d = std::getenv("NEMF_DIRECT_WORK");
    REQUIRE_MESSAGE(d != nullptr, "NEMF_DIRECT_WORK is not set (run through ctest: inbetween_direct)");
    return d;
}

struct direct_model {
    nemf_test::aligned_buffer bytes;
    nemf::model m;
    explicit direct_model(const std::string& path) {
        REQUIRE_MESSAGE(nemf_test::read_file(path, bytes), path);
        REQUIRE(nemf::model::create(bytes.data(), bytes.size(), m).ok());
    }
};

// The golden of nemf_tools.direct --golden (its docstring gives the layout): the window's poses (clip, with
// the clip's bone offsets), its mask and the PyTorch z.
struct golden {
    std::uint32_t zl = 0, zg = 0;  // the window is clip.T frames of clip.J joints
    std::vector<std::uint8_t> observed;
    nemf_test::pose_clip clip;
    std::vector<float> z_l, z_g;
    explicit golden(const std::string& path) {
        nemf_test::aligned_buffer b;
        REQUIRE_MESSAGE(nemf_test::read_file(path, b), path);
        REQUIRE(b.size() > 20);
        REQUIRE(std::memcmp(b.data(), "NDGZ", 4) == 0);
        clip.T = nemf_test::get_u32(b.data() + 4);
        clip.J = nemf_test::get_u32(b.data() + 8);
        zl = nemf_test::get_u32(b.data() + 12);
        zg = nemf_test::get_u32(b.data() + 16);
        const std::size_t F = clip.T, J = clip.J;
        REQUIRE(b.size() == 20 + 4 * (F + F * J * 4 + F * 3 + J * 3 + zl + zg));
        const unsigned char* p = b.data() + 20;
        auto next = [&]() {
            float v;
            std::memcpy(&v, p, 4);
            p += 4;
            return v;
        };
        for (std::size_t f = 0; f < F; ++f) observed.push_back(next() != 0.0f ? 1 : 0);
        for (std::size_t i = 0; i < F * J; ++i) {
            glm::quat g;
            g.w = next();
            g.x = next();
            g.y = next();
            g.z = next();
            clip.q.push_back(g);
        }
        for (std::size_t f = 0; f < F; ++f) {
            glm::vec3 v;
            v.x = next();
            v.y = next();
            v.z = next();
            clip.tr.push_back(v);
        }
        for (std::size_t i = 0; i < J * 3; ++i) clip.offsets.push_back(next());
        for (std::uint32_t i = 0; i < zl; ++i) z_l.push_back(next());
        for (std::uint32_t i = 0; i < zg; ++i) z_g.push_back(next());
    }
    nemf::pose_view view() const { return clip.view(); }
};

// The largest |a - b|, infinity as soon as one difference is NaN (a plain loop: GCC 12's aarch64 vectoriser
// crashes on the std::fmax reduction this was).
double max_abs(const std::vector<float>& a, const std::vector<float>& b) {
    double e = 0.0;
    for (std::size_t i = 0; i < a.size(); ++i) {
        const double d = std::fabs(double(a[i]) - double(b[i]));
        if (std::isnan(d)) return std::numeric_limits<double>::infinity();
        if (d > e) e = d;
    }
    return e;
}
double max_abs(const std::vector<float>& a) { return max_abs(a, std::vector<float>(a.size(), 0.0f)); }

}  // namespace

TEST_CASE("direct golden: nemf::direct_latents gives the PyTorch module's z on a CMU window") {
    const std::string dir = work_dir();
    direct_model dm(dir + "/model.nemf");
    const nemf::model& m = dm.m;
    REQUIRE(m.has_inbetween_encoders());
    std::vector<unsigned char> ws(nemf::direct_latents_workspace_size_bytes(m));
    REQUIRE(!ws.empty());
    for (const char* name : {"golden_gap.bin", "golden_every.bin"}) {
        CAPTURE(name);
        const golden g(dir + "/" + name);
        REQUIRE(g.zl == m.arch().z_l_size);
        REQUIRE(g.zg == m.arch().z_g_size);
        std::vector<float> z_l(g.zl), z_g(g.zg);
        const nemf::result r = nemf::direct_latents(m, g.view(), g.observed.data(), z_l.data(), z_l.size(), z_g.data(),
                                                    z_g.size(), ws.data(), ws.size());
        REQUIRE_MESSAGE(r.ok(), r.message);
        // float features and encoders against PyTorch float: agreement far below the latents' own size
        const double el = max_abs(z_l, g.z_l), eg = max_abs(z_g, g.z_g);
        MESSAGE("max |z_l - torch| = " << el << " (|z_l| max " << max_abs(g.z_l) << "), max |z_g - torch| = " << eg);
        CHECK(el < 2e-3 * (1.0 + max_abs(g.z_l)));
        CHECK(eg < 2e-3 * (1.0 + max_abs(g.z_g)));
        // The mask matters: all frames observed gives another z (this model's mask weights are not zero).
        std::vector<std::uint8_t> all(g.clip.T, 1);
        std::vector<float> a_l(g.zl), a_g(g.zg);
        REQUIRE(nemf::direct_latents(m, g.view(), all.data(), a_l.data(), a_l.size(), a_g.data(), a_g.size(), ws.data(),
                                     ws.size()).ok());
        MESSAGE("all frames observed instead: max |z_l - z_l(mask)| = " << max_abs(a_l, z_l));
        CHECK(max_abs(a_l, z_l) > 10 * el);
        CHECK(max_abs(a_l, z_l) > 4e-3 * (1.0 + max_abs(g.z_l)));  // beyond the tolerance above
        // Hidden frames are not read: poison them and get the same z.
        golden h = g;
        for (std::uint32_t f = 0; f < h.clip.T; ++f)
            if (!h.observed[f]) {
                h.clip.tr[f].x = std::numeric_limits<float>::quiet_NaN();
                h.clip.q[std::size_t{f} * h.clip.J].w = 0.0f;
                h.clip.q[std::size_t{f} * h.clip.J].x = 0.0f;
                h.clip.q[std::size_t{f} * h.clip.J].y = 0.0f;
                h.clip.q[std::size_t{f} * h.clip.J].z = 0.0f;
            }
        std::vector<float> p_l(g.zl), p_g(g.zg);
        REQUIRE(nemf::direct_latents(m, h.view(), h.observed.data(), p_l.data(), p_l.size(), p_g.data(), p_g.size(),
                                     ws.data(), ws.size()).ok());
        CHECK(max_abs(p_l, z_l) == 0.0);
        CHECK(max_abs(p_g, z_g) == 0.0);
    }
}

TEST_CASE("direct refusals: no sections, no or one observed frame, a window too long, bad sizes and values") {
    const std::string dir = work_dir();
    direct_model dm(dir + "/model.nemf");
    const nemf::model& m = dm.m;
    const golden g(dir + "/golden_gap.bin");
    std::vector<unsigned char> ws(nemf::direct_latents_workspace_size_bytes(m));
    std::vector<float> z_l(g.zl), z_g(g.zg);
    auto run = [&](const nemf::model& mm, const nemf::pose_view& v, const std::uint8_t* obs, std::size_t nl,
                   std::size_t ng, std::size_t wsb) {
        return nemf::direct_latents(mm, v, obs, z_l.data(), nl, z_g.data(), ng, ws.data(), wsb);
    };
    auto has = [](const nemf::result& r, const char* text) { return std::string(r.message).find(text) != std::string::npos; };

    // The shipped model has no LENM / GENM.
    direct_model plain(std::string(NEMF_SOURCE_DIR) + "/models/default.nemf");
    CHECK(!plain.m.has_inbetween_encoders());
    CHECK(nemf::direct_latents_workspace_size_bytes(plain.m) == 0);
    nemf::result r = run(plain.m, g.view(), g.observed.data(), g.zl, g.zg, ws.size());
    CHECK(r.code == nemf::status::bad_argument);
    CHECK(has(r, "no in-betweening encoders (LENM, GENM"));

    std::vector<std::uint8_t> none(g.clip.T, 0), one(g.clip.T, 0), two(g.clip.T, 0);
    one[5] = 1;
    two[5] = two[100] = 1;
    r = run(m, g.view(), none.data(), g.zl, g.zg, ws.size());
    CHECK(r.code == nemf::status::bad_argument);
    CHECK(has(r, "no frame of the window is observed"));
    r = run(m, g.view(), one.data(), g.zl, g.zg, ws.size());
    CHECK(r.code == nemf::status::bad_argument);
    CHECK(has(r, "only one frame of the window is observed"));
    CHECK(run(m, g.view(), two.data(), g.zl, g.zg, ws.size()).ok());  // two are enough

    // A window longer than the encoders take.
    const std::uint32_t W = m.encoder(nemf::encoder_id::inbetween_local).input_frames;
    REQUIRE(W == g.clip.T);
    std::vector<glm::quat> q(g.clip.q);
    q.insert(q.end(), g.clip.q.begin(), g.clip.q.begin() + g.clip.J);
    std::vector<glm::vec3> t(g.clip.tr);
    t.push_back(g.clip.tr.back());
    std::vector<std::uint8_t> obs(g.observed);
    obs.push_back(1);
    nemf::pose_view longer = g.view();
    longer.frames = W + 1;
    longer.local_rotations = q.data();
    longer.root_translations = t.data();
    r = run(m, longer, obs.data(), g.zl, g.zg, ws.size());
    CHECK(r.code == nemf::status::bad_argument);
    CHECK(has(r, "more than the in-betweening encoders take"));
    // A shorter window is accepted (its last frame repeats).
    nemf::pose_view shorter = g.view();
    shorter.frames = W - 8;
    CHECK(run(m, shorter, g.observed.data(), g.zl, g.zg, ws.size()).ok());

    r = run(m, g.view(), g.observed.data(), g.zl - 1, g.zg, ws.size());
    CHECK(r.code == nemf::status::bad_latent_size);
    r = run(m, g.view(), g.observed.data(), g.zl, g.zg, ws.size() - 1);
    CHECK(r.code == nemf::status::buffer_too_small);
    r = run(m, g.view(), nullptr, g.zl, g.zg, ws.size());
    CHECK(r.code == nemf::status::null_argument);
    nemf::pose_view wrong = g.view();
    wrong.joints = g.clip.J - 1;
    CHECK(run(m, wrong, g.observed.data(), g.zl, g.zg, ws.size()).code == nemf::status::bad_argument);
    // A non-finite observed frame is refused, with its frame.
    golden bad = g;
    std::uint32_t f0 = 0;
    while (!bad.observed[f0]) ++f0;
    bad.clip.tr[f0].y = std::numeric_limits<float>::infinity();
    r = run(m, bad.view(), bad.observed.data(), g.zl, g.zg, ws.size());
    CHECK(r.code == nemf::status::non_finite_input);
    CHECK(has(r, "frame"));
}
