// The motion front end (include/nemf/motion.hpp) on the shipped model: the window sampler, the
// features of a synthetic clip against hand-checkable values, and the status of every kind of bad input.
// The cross-check against the tools' double-precision features on a CMU clip is tests/tools/test_motion_front.cpp.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "nemf/nemf.hpp"
#include "pose_clip.hpp"
#include "test_support.hpp"

namespace {

using nemf_test::wxyz;

struct shipped {
    nemf_test::aligned_buffer bytes;
    nemf::model m;
    shipped() {
        REQUIRE(nemf_test::read_file(std::string(NEMF_SOURCE_DIR) + "/models/default.nemf", bytes));
        REQUIRE(nemf::model::create(bytes.data(), bytes.size(), m).ok());
    }
};

// The test clip (pose_clip.hpp): joint j turns about x by 0.01 j sin(0.1 t) rad, the root walks along +z at
// 1.5 m/s and turns about y by 0.02 t rad.
struct clip : nemf_test::pose_clip {
    clip(std::uint32_t T_, std::uint32_t J_, float fps) : nemf_test::pose_clip(nemf_test::turning_walk(T_, J_, fps)) {}
};

}  // namespace

TEST_CASE("window_starts, window_count and window_weight") {
    std::uint32_t s[8] = {};
    CHECK(nemf::window_starts(100, 128, 64, s, 8) == 1);
    CHECK(s[0] == 0);
    CHECK(nemf::window_starts(128, 128, 64, s, 8) == 1);
    CHECK(nemf::window_starts(200, 128, 64, s, 8) == 3);
    CHECK((s[0] == 0 && s[1] == 64 && s[2] == 72));
    CHECK(nemf::window_starts(256, 128, 64, s, 8) == 3);
    CHECK((s[0] == 0 && s[1] == 64 && s[2] == 128));
    CHECK(nemf::window_starts(192, 128, 64, s, 8) == 2);
    CHECK((s[0] == 0 && s[1] == 64));
    CHECK(nemf::window_starts(1000, 128, 0, s, 8) == 1);
    CHECK(nemf::window_count(1000, 128, 64) == 15);  // 0 .. 832 by 64 (14), then 872
    std::uint32_t one[1] = {7};
    CHECK(nemf::window_starts(1000, 128, 64, one, 1) == 15);
    CHECK(one[0] == 0);
    CHECK(nemf::window_starts(1000, 128, 64, nullptr, 0) == 15);
    CHECK(nemf::window_weight(10, 128, 0, 3) == 1.0);
    CHECK(nemf::window_weight(120, 128, 2, 3) == 1.0);
    CHECK(nemf::window_weight(-1, 128, 1, 3) == 0.0);
    CHECK(nemf::window_weight(129, 128, 1, 3) == 0.0);
    CHECK(nemf::window_weight(63.5, 128, 1, 3) == doctest::Approx(1.0));
    CHECK(nemf::window_weight(0, 128, 1, 3) == doctest::Approx(std::pow(std::sin(3.14159265358979 * 0.5 / 128), 2)));
}

TEST_CASE("encoder_features of a synthetic clip: sizes, root terms and edge frames") {
    shipped s;
    const nemf::model& m = s.m;
    const std::uint32_t J = m.arch().num_joints;
    const nemf::encoder_program& lp = m.encoder(nemf::encoder_id::local);
    const nemf::encoder_program& gp = m.encoder(nemf::encoder_id::global);
    REQUIRE(lp.present);
    REQUIRE(gp.present);
    const std::uint32_t W = lp.input_frames, C = gp.input_channels;
    CHECK(nemf::encoder_input_floats(m, nemf::encoder_id::local) == std::size_t{W} * 15 * J);
    CHECK(nemf::encoder_input_floats(m, nemf::encoder_id::global) == std::size_t{W} * C);
    const clip c(W / 2, J, m.arch().fps);  // shorter than a window: the rest repeats the last frame
    std::vector<float> xl(std::size_t{W} * 15 * J), xg(std::size_t{W} * C);
    std::vector<unsigned char> ws(nemf::encoder_features_workspace_size_bytes(m));
    const nemf::result r = nemf::encoder_features(m, c.view(), 0, xl.data(), xl.size(), xg.data(), xg.size(), ws.data(), ws.size());
    REQUIRE_MESSAGE(r.ok(), r.message);
    for (std::uint32_t t = 0; t < W; ++t) {
        const std::uint32_t f = t < c.T ? t : c.T - 1;
        // Joint 0: at the origin, identity global rotation, no velocity; root orientation Ry(0.02 f).
        const float* o = &xl[std::size_t{t} * J * 15];
        for (int k = 0; k < 6; ++k) CHECK(o[k] == 0.0f);
        CHECK(o[6] == 1.0f);
        CHECK(o[10] == 1.0f);
        for (int k = 12; k < 15; ++k) CHECK(o[k] == 0.0f);
        const float a = 0.02f * static_cast<float>(f);
        const float* g = &xg[std::size_t{t} * C];
        CHECK(g[0] == doctest::Approx(std::cos(a)).epsilon(1e-5));
        CHECK(g[2] == doctest::Approx(std::sin(a)).epsilon(1e-5));
        CHECK(g[4] == doctest::Approx(1.0).epsilon(1e-5));
        if (C == 9) {  // 1.5 m/s along world +z, heading a: (-1.5 sin a, 0, 1.5 cos a) in the heading frame
            CHECK(g[6] == doctest::Approx(-1.5 * std::sin(a)).epsilon(1e-4));
            CHECK(std::fabs(g[7]) < 1e-4f);
            CHECK(g[8] == doctest::Approx(1.5 * std::cos(a)).epsilon(1e-4));
        }
        if (t >= c.T) {  // repeated frames
            for (std::size_t k = 0; k < std::size_t{J} * 15; ++k) CHECK(xl[std::size_t{t} * J * 15 + k] == xl[std::size_t{(c.T - 1)} * J * 15 + k]);
        }
    }
    // Angular velocity of joint 1 (about x): d/dt of 0.01 sin(0.1 t) rad per frame, central difference.
    const std::uint32_t t = 10;
    auto angle = [](float f) { return 0.01f * std::sin(0.1f * f); };
    const float expect = (angle(static_cast<float>(t + 1)) - angle(static_cast<float>(t - 1))) / 2.0f * m.arch().fps;
    CHECK(xl[(std::size_t{t} * J + 1) * 15 + 12] == doctest::Approx(expect).epsilon(1e-3));
    // window_frames: the features of the whole clip cut to n frames, the last of them repeated after.
    {
        const clip long_clip(200, J, m.arch().fps);
        const std::uint32_t first = 22, n = 100;
        std::vector<float> al(xl.size()), ag(xg.size()), bl(xl.size()), bg(xg.size());
        REQUIRE(nemf::encoder_features(m, long_clip.view(), first, al.data(), al.size(), ag.data(), ag.size(), ws.data(), ws.size()).ok());
        REQUIRE(nemf::encoder_features(m, long_clip.view(), first, bl.data(), bl.size(), bg.data(), bg.size(), ws.data(), ws.size(), n).ok());
        const std::size_t L = std::size_t{J} * 15;
        for (std::uint32_t u = 0; u < W; ++u) {
            const std::uint32_t src = u < n ? u : n - 1;
            bool same = true;
            for (std::size_t k = 0; k < L; ++k) same = same && bl[u * L + k] == al[src * L + k];
            for (std::uint32_t k = 0; k < C; ++k) same = same && bg[u * C + k] == ag[src * C + k];
            CHECK_MESSAGE(same, "window frame " << u);
        }
        CHECK(nemf::encoder_features(m, long_clip.view(), 150, bl.data(), bl.size(), bg.data(), bg.size(), ws.data(), ws.size(), 51).code ==
              nemf::status::bad_argument);
        CHECK(nemf::encoder_features(m, long_clip.view(), 150, bl.data(), bl.size(), bg.data(), bg.size(), ws.data(), ws.size(), 50).ok());
    }
    // The subject's own offsets change the positions, not the rotations.
    std::vector<float> offs(m.skeleton().offsets, m.skeleton().offsets + std::size_t{J} * 3);
    for (float& v : offs) v *= 2.0f;
    nemf::pose_view v2 = c.view();
    v2.offsets = offs.data();
    std::vector<float> xl2(xl.size()), xg2(xg.size());
    REQUIRE(nemf::encoder_features(m, v2, 0, xl2.data(), xl2.size(), xg2.data(), xg2.size(), ws.data(), ws.size()).ok());
    for (std::size_t k = 0; k < xl.size(); ++k) {
        const std::size_t ch = k % 15;
        if (ch < 6) CHECK(xl2[k] == doctest::Approx(2.0f * xl[k]).epsilon(1e-5).scale(1e-3));
        else CHECK(xl2[k] == xl[k]);
    }
    for (std::size_t k = 0; k < xg.size(); ++k) CHECK(xg2[k] == xg[k]);
}

TEST_CASE("encode_window: latents of the synthetic clip, and the bad inputs each get their status") {
    shipped s;
    const nemf::model& m = s.m;
    const std::uint32_t J = m.arch().num_joints;
    const clip c(200, J, m.arch().fps);
    std::vector<float> zl(m.arch().z_l_size), zg(m.arch().z_g_size);
    std::vector<unsigned char> ws(nemf::encode_window_workspace_size_bytes(m));
    nemf::result r = nemf::encode_window(m, c.view(), 72, zl.data(), zl.size(), zg.data(), zg.size(), ws.data(), ws.size());
    REQUIRE_MESSAGE(r.ok(), r.message);
    for (float v : zl) CHECK(std::isfinite(v));
    for (float v : zg) CHECK(std::isfinite(v));

    auto enc = [&](const nemf::pose_view& v, std::uint32_t start, std::size_t ws_bytes, std::size_t nl, std::size_t ng) {
        return nemf::encode_window(m, v, start, zl.data(), nl, zg.data(), ng, ws.data(), ws_bytes);
    };
    const std::size_t L = zl.size(), G = zg.size(), B = ws.size();
    nemf::pose_view v = c.view();
    CHECK(enc(v, 0, B - 1, L, G).code == nemf::status::buffer_too_small);
    CHECK(enc(v, 0, B, L + 1, G).code == nemf::status::bad_latent_size);
    CHECK(enc(v, 0, B, L, G - 1).code == nemf::status::bad_latent_size);
    CHECK(enc(v, 200, B, L, G).code == nemf::status::bad_argument);
    r = enc(v, 200, B, L, G);
    CHECK(std::string(r.message).find("window start 200") != std::string::npos);
    v.local_rotations = nullptr;
    CHECK(enc(v, 0, B, L, G).code == nemf::status::null_argument);
    v = c.view();
    v.root_translations = nullptr;
    CHECK(enc(v, 0, B, L, G).code == nemf::status::null_argument);
    v = c.view();
    v.frames = 0;
    CHECK(enc(v, 0, B, L, G).code == nemf::status::bad_argument);
    v = c.view();
    v.joints = J - 1;
    CHECK(enc(v, 0, B, L, G).code == nemf::status::bad_argument);
    CHECK(nemf::encode_window(m, c.view(), 0, nullptr, L, zg.data(), G, ws.data(), B).code == nemf::status::null_argument);
    CHECK(nemf::encode_window(m, c.view(), 0, zl.data(), L, zg.data(), G, nullptr, B).code == nemf::status::null_argument);

    clip bad = c;
    bad.q[std::size_t{150} * J + 3].x = std::numeric_limits<float>::quiet_NaN();
    r = enc(bad.view(), 72, B, L, G);  // frame 150 is inside the window 72 .. 199
    CHECK(r.code == nemf::status::non_finite_input);
    CHECK(std::string(r.message).find("frame 150 joint 3") != std::string::npos);
    CHECK(enc(bad.view(), 0, B, L, G).ok());  // window 0 .. 127 (and frame 128 for its velocity) does not read it
    bad = c;
    bad.tr[5].y = std::numeric_limits<float>::infinity();
    CHECK(enc(bad.view(), 0, B, L, G).code == nemf::status::non_finite_input);
    bad = c;
    bad.q[7] = wxyz(0, 0, 0, 0);
    CHECK(enc(bad.view(), 0, B, L, G).code == nemf::status::bad_argument);
    std::vector<float> offs(std::size_t{J} * 3, 0.1f);
    offs[4] = std::numeric_limits<float>::quiet_NaN();
    v = c.view();
    v.offsets = offs.data();
    CHECK(enc(v, 0, B, L, G).code == nemf::status::non_finite_input);

    // encoder_features' own checks.
    std::vector<float> xl(nemf::encoder_input_floats(m, nemf::encoder_id::local)), xg(nemf::encoder_input_floats(m, nemf::encoder_id::global));
    std::vector<unsigned char> fw(nemf::encoder_features_workspace_size_bytes(m));
    CHECK(nemf::encoder_features(m, c.view(), 0, xl.data(), xl.size() - 1, xg.data(), xg.size(), fw.data(), fw.size()).code ==
          nemf::status::bad_argument);
    CHECK(nemf::encoder_features(m, c.view(), 0, xl.data(), xl.size(), xg.data(), xg.size() + 1, fw.data(), fw.size()).code ==
          nemf::status::bad_argument);
    CHECK(nemf::encoder_features(m, c.view(), 0, xl.data(), xl.size(), xg.data(), xg.size(), fw.data(), fw.size() - 1).code ==
          nemf::status::buffer_too_small);
    CHECK(nemf::encoder_features(m, c.view(), 0, nullptr, xl.size(), xg.data(), xg.size(), fw.data(), fw.size()).code ==
          nemf::status::null_argument);

    // A model never created, and a model without encoders or skeleton.
    nemf::model none;
    CHECK(nemf::encode_window(none, c.view(), 0, zl.data(), L, zg.data(), G, ws.data(), B).code == nemf::status::invalid_model);
    CHECK(nemf::encode_window_workspace_size_bytes(none) == 0);
    nemf_test::aligned_buffer small_bytes;
    REQUIRE(nemf_test::read_file(nemf_test::fixture_path("small_v1.nemf"), small_bytes));
    nemf::model small;
    REQUIRE(nemf::model::create(small_bytes.data(), small_bytes.size(), small).ok());
    REQUIRE_FALSE((small.has_skeleton() && small.encoder(nemf::encoder_id::local).present));
    r = nemf::encode_window(small, c.view(), 0, zl.data(), L, zg.data(), G, ws.data(), B);
    CHECK(r.code == nemf::status::bad_argument);
    MESSAGE("small_v1: " << r.message);
    CHECK(std::strlen(r.message) > 0);
}

TEST_CASE("reconstruct_clip: a synthetic clip of 200 frames at 60 fps output, and its bad inputs") {
    shipped s;
    const nemf::model& m = s.m;
    const std::uint32_t J = m.arch().num_joints;
    const clip c(200, J, m.arch().fps);
    const std::uint32_t N = 399;  // 0 .. 199 model frames at twice the rate
    std::vector<glm::quat> q(std::size_t{N} * J);
    std::vector<glm::vec3> tr(N);
    nemf::clip_span out;
    out.frames = N;
    out.local_rotations = q.data();
    out.root_translations = tr.data();
    nemf::clip_options opt;
    opt.fps = 2.0f * m.arch().fps;
    std::vector<unsigned char> ws(nemf::reconstruct_clip_workspace_size_bytes(m, N));
    nemf::result r = nemf::reconstruct_clip(m, c.view(), opt, out, ws.data(), ws.size());
    REQUIRE_MESSAGE(r.ok(), r.message);
    for (const glm::quat& x : q) {
        CHECK(x.w >= 0.0f);
        CHECK(std::fabs(x.w * x.w + x.x * x.x + x.y * x.y + x.z * x.z - 1.0f) < 1e-5f);
    }
    CHECK(tr[0].x == c.tr[0].x);  // the path starts at the clip's first root position (horizontal axes)
    CHECK(tr[0].z == c.tr[0].z);
    for (const glm::vec3& t : tr) CHECK(std::isfinite(t.x + t.y + t.z));

    CHECK(nemf::reconstruct_clip(m, c.view(), opt, out, ws.data(), ws.size() - 1).code == nemf::status::buffer_too_small);
    nemf::clip_options bad_fps = opt;
    bad_fps.fps = -1.0f;
    CHECK(nemf::reconstruct_clip(m, c.view(), bad_fps, out, ws.data(), ws.size()).code == nemf::status::bad_argument);
    nemf::clip_span none = out;
    none.root_translations = nullptr;
    CHECK(nemf::reconstruct_clip(m, c.view(), opt, none, ws.data(), ws.size()).code == nemf::status::null_argument);
    none = out;
    none.frames = 0;
    CHECK(nemf::reconstruct_clip(m, c.view(), opt, none, ws.data(), ws.size()).code == nemf::status::bad_argument);
    nemf::pose_view v = c.view();
    v.frames = 0;
    CHECK(nemf::reconstruct_clip(m, v, opt, out, ws.data(), ws.size()).code == nemf::status::bad_argument);
    clip bad = c;
    bad.q[std::size_t{199} * J + 2].z = std::numeric_limits<float>::quiet_NaN();  // any frame of the clip is read
    r = nemf::reconstruct_clip(m, bad.view(), opt, out, ws.data(), ws.size());
    CHECK(r.code == nemf::status::non_finite_input);
    CHECK(std::string(r.message).find("frame 199 joint 2") != std::string::npos);
    CHECK(nemf::reconstruct_clip(m, c.view(), opt, out, nullptr, ws.size()).code == nemf::status::null_argument);
}
