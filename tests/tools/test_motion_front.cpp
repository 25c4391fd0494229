// The library's motion front end (include/nemf/motion.hpp) against the tools' double-precision feature
// pipeline (tools/motion/motion_prep.hpp compute_features + reconstruct.hpp window_features) on a real
// CMU clip (05_01 through prepare_cmu, fed to the library as quaternions), and the latents it gives
// against the encoders run on the tools' features. Skips without the clip.
#include <doctest/doctest.h>

#include <cmath>
#include <fstream>
#include <string>
#include <vector>

#include "motion/bvh.hpp"
#include "motion/motion_prep.hpp"
#include "motion/reconstruct.hpp"
#include "nemf/nemf.hpp"
#include "shipped_clip.hpp"
#include "test_support.hpp"


using namespace nemf::motion;

namespace {

struct library_poses {
    std::vector<glm::quat> q;
    std::vector<glm::vec3> tr;
    std::vector<float> offsets;
};

// The prepared poses as library input: local rotations (joint 0: the root's world rotation) as w-first
// quaternions, the root's world translation, the clip's own offsets.
void to_library(const pose_sequence& s, library_poses& out) {
    const std::size_t J = s.joints();
    out.q.resize(s.frames * J);
    out.tr.resize(s.frames);
    double w[4];
    for (std::size_t f = 0; f < s.frames; ++f) {
        for (std::size_t j = 0; j < J; ++j) {
            nemf::rot::quat_from_matrix(s.rot(f, j), w);
            glm::quat& q = out.q[f * J + j];
            q.w = float(w[0]);
            q.x = float(w[1]);
            q.y = float(w[2]);
            q.z = float(w[3]);
        }
        out.tr[f] = glm::vec3(float(s.trans(f, 0)[0]), float(s.trans(f, 0)[1]), float(s.trans(f, 0)[2]));
    }
    out.offsets.assign(s.skel.offsets.begin(), s.skel.offsets.end());
}

// The shipped model and CMU 05_01 prepared at 30 fps, both cases' input; load() is false (the case is
// skipped with a message) when the clip is absent.
struct shipped_05_01 {
    nemf_test::aligned_buffer bytes;
    nemf::model m;
    bvh_clip clip;
    prepared_clip prep;
    bool load() { return nemf_test::load_model_and_clip("05_01", bytes, m, clip, prep); }
};

float max_abs_diff(const std::vector<float>& a, const std::vector<float>& b) {
    REQUIRE(a.size() == b.size());
    float d = 0.0f;
    for (std::size_t k = 0; k < a.size(); ++k) d = std::fmax(d, std::fabs(a[k] - b[k]));
    return d;
}

}  // namespace

TEST_CASE("library encoder features and latents match the tools' on CMU 05_01") {
    shipped_05_01 fx;
    if (!fx.load()) return;
    const nemf::model& m = fx.m;
    const prepared_clip& prep = fx.prep;
    const std::uint32_t J = m.arch().num_joints;
    REQUIRE(prep.poses.joints() == J);
    const nemf::encoder_program& lp = m.encoder(nemf::encoder_id::local);
    const nemf::encoder_program& gp = m.encoder(nemf::encoder_id::global);
    const std::uint32_t W = lp.input_frames, C = gp.input_channels;
    const std::size_t T = prep.features.frames;

    // The tools' features on the model's skeleton: the same poses with the model's SKEL offsets.
    pose_sequence on_model = prep.poses;
    for (std::size_t k = 0; k < std::size_t{J} * 3; ++k) on_model.skel.offsets[k] = m.skeleton().offsets[k];
    motion_features f_model;
    REQUIRE(compute_features(on_model, f_model).ok);

    library_poses lib;
    to_library(prep.poses, lib);
    nemf::pose_view own;  // the clip's own skeleton
    own.frames = static_cast<std::uint32_t>(T);
    own.joints = J;
    own.local_rotations = lib.q.data();
    own.root_translations = lib.tr.data();
    own.offsets = lib.offsets.data();
    nemf::pose_view model_skel = own;  // the model's
    model_skel.offsets = nullptr;

    std::vector<float> xl(nemf::encoder_input_floats(m, nemf::encoder_id::local)),
        xg(nemf::encoder_input_floats(m, nemf::encoder_id::global));
    std::vector<unsigned char> ws(nemf::encoder_features_workspace_size_bytes(m));
    std::vector<long long> starts = window_starts(T, W, 64);
    starts.push_back(static_cast<long long>(T) - 5);  // a window mostly past the end (repeated last frame)
    float d_local = 0, d_global = 0, d_local_own = 0, d_global_own = 0, d_skeletons = 0;
    for (long long s0 : starts) {
        {  // the two skeletons give different positions: the offsets reach the features
            std::vector<float> al, ag, bl, bg;
            REQUIRE(window_features(f_model, s0, W, J, al, ag, C).ok);
            REQUIRE(window_features(prep.features, s0, W, J, bl, bg, C).ok);
            d_skeletons = std::fmax(d_skeletons, max_abs_diff(al, bl));
        }
        std::vector<float> tl, tg;
        REQUIRE(window_features(f_model, s0, W, J, tl, tg, C).ok);
        nemf::result r = nemf::encoder_features(m, model_skel, static_cast<std::uint32_t>(s0), xl.data(), xl.size(), xg.data(),
                                                xg.size(), ws.data(), ws.size());
        REQUIRE_MESSAGE(r.ok(), r.message);
        d_local = std::fmax(d_local, max_abs_diff(xl, tl));
        d_global = std::fmax(d_global, max_abs_diff(xg, tg));
        REQUIRE(window_features(prep.features, s0, W, J, tl, tg, C).ok);
        r = nemf::encoder_features(m, own, static_cast<std::uint32_t>(s0), xl.data(), xl.size(), xg.data(), xg.size(), ws.data(),
                                   ws.size());
        REQUIRE_MESSAGE(r.ok(), r.message);
        d_local_own = std::fmax(d_local_own, max_abs_diff(xl, tl));
        d_global_own = std::fmax(d_global_own, max_abs_diff(xg, tg));
    }
    MESSAGE("05_01 (" << T << " frames, " << starts.size() << " windows, global " << C
                      << " channels): max |library - tools| feature difference, model skeleton: local " << d_local << ", global "
                      << d_global << "; clip's own skeleton: local " << d_local_own << ", global " << d_global_own);
    MESSAGE("largest feature difference between the model's and the clip's skeleton: " << d_skeletons);
    CHECK(d_skeletons > 1e-3f);
    CHECK(d_local < 1e-4f);
    CHECK(d_global < 1e-4f);
    CHECK(d_local_own < 1e-4f);
    CHECK(d_global_own < 1e-4f);

    // Latents: the library's encode_window against nemf::encode on the tools' double features, and the
    // tools' encode_window (the wrapper the CLI calls) against the library's on the same poses.
    std::vector<float> zl(m.arch().z_l_size), zg(m.arch().z_g_size), ref_l(zl.size()), ref_g(zg.size());
    std::vector<unsigned char> ew(nemf::encode_window_workspace_size_bytes(m));
    std::vector<unsigned char> wl(nemf::encoder_workspace_size_bytes(m, nemf::encoder_id::local)),
        wg(nemf::encoder_workspace_size_bytes(m, nemf::encoder_id::global));
    float dz_l = 0, dz_g = 0, zmax = 0, dz_wrap = 0;
    for (long long s0 : starts) {
        std::vector<float> tl, tg;
        REQUIRE(window_features(prep.features, s0, W, J, tl, tg, C).ok);
        REQUIRE(nemf::encode(m, nemf::encoder_id::local, tl.data(), tl.size(), wl.data(), wl.size(), ref_l.data()) == nemf::status::ok);
        REQUIRE(nemf::encode(m, nemf::encoder_id::global, tg.data(), tg.size(), wg.data(), wg.size(), ref_g.data()) == nemf::status::ok);
        const nemf::result r = nemf::encode_window(m, own, static_cast<std::uint32_t>(s0), zl.data(), zl.size(), zg.data(), zg.size(),
                                                   ew.data(), ew.size());
        REQUIRE_MESSAGE(r.ok(), r.message);
        dz_l = std::fmax(dz_l, max_abs_diff(zl, ref_l));
        dz_g = std::fmax(dz_g, max_abs_diff(zg, ref_g));
        for (float v : ref_l) zmax = std::fmax(zmax, std::fabs(v));
        std::vector<float> tool_l, tool_g;
        REQUIRE(encode_window(m, prep.features, s0, tool_l, tool_g).ok);
        dz_wrap = std::fmax(dz_wrap, std::fmax(max_abs_diff(tool_l, zl), max_abs_diff(tool_g, zg)));
    }
    MESSAGE("05_01: max |z library - z from the tools' features|: z_l " << dz_l << ", z_g " << dz_g << " (max |z_l| " << zmax
                                                                       << "); tools' encode_window vs library: " << dz_wrap);
    CHECK(dz_l < 2e-3f);
    CHECK(dz_g < 2e-3f);
    CHECK(dz_wrap < 1e-4f);
}

TEST_CASE("reconstruct_clip matches the tools' reconstruct() on CMU 05_01") {
    shipped_05_01 fx;
    if (!fx.load()) return;
    const nemf::model& m = fx.m;
    const prepared_clip& prep = fx.prep;
    const std::uint32_t J = m.arch().num_joints;
    library_poses lib;
    to_library(prep.poses, lib);
    nemf::pose_view own;
    own.frames = static_cast<std::uint32_t>(prep.features.frames);
    own.joints = J;
    own.local_rotations = lib.q.data();
    own.root_translations = lib.tr.data();
    own.offsets = lib.offsets.data();
    for (double fps : {0.0, 60.0, 24.0}) {
        for (std::uint32_t stride : {64u, 16u}) {
            reconstruct_options opt;
            opt.fps = fps;
            opt.stride = stride;
            reconstruction rec;
            REQUIRE(reconstruct(m, prep, duration_seconds(fx.clip, prep.dropped_first_frame), opt, rec).ok);
            const std::size_t N = rec.frames;
            std::vector<glm::quat> q(N * J);
            std::vector<glm::vec3> tr(N), pos(N * J), vel(N);
            nemf::clip_span span;
            span.frames = static_cast<std::uint32_t>(N);
            span.local_rotations = q.data();
            span.root_translations = tr.data();
            span.positions = pos.data();
            span.root_velocity = vel.data();
            nemf::clip_options co;
            co.fps = static_cast<float>(fps);
            co.stride = stride;
            std::vector<unsigned char> ws(nemf::reconstruct_clip_workspace_size_bytes(m, span.frames));
            const nemf::result r = nemf::reconstruct_clip(m, own, co, span, ws.data(), ws.size());
            REQUIRE_MESSAGE(r.ok(), r.message);
            double d_rot = 0, d_root = 0, d_pos = 0, d_tr = 0, d_vel = 0;
            for (std::size_t i = 0; i < N; ++i) {
                for (std::uint32_t j = 0; j < J; ++j) {
                    const glm::quat& x = q[i * J + j];
                    const double w4[4] = {x.w, x.x, x.y, x.z};
                    double R[9];
                    nemf::rot::matrix_from_quat(w4, R);
                    const double* ref = j == 0 ? &rec.root_rot[i * 9] : &rec.local_rot[(i * J + j) * 9];
                    for (int k = 0; k < 9; ++k) (j == 0 ? d_root : d_rot) = std::fmax(j == 0 ? d_root : d_rot, std::fabs(R[k] - ref[k]));
                    for (int c = 0; c < 3; ++c) d_pos = std::fmax(d_pos, std::fabs(pos[i * J + j][c] - rec.pos[(i * J + j) * 3 + c]));
                }
                for (int c = 0; c < 3; ++c) {
                    d_tr = std::fmax(d_tr, std::fabs(tr[i][c] - rec.trans[i * 3 + c]));
                    d_vel = std::fmax(d_vel, std::fabs(vel[i][c] - rec.root_vel[i * 3 + c]));
                }
            }
            MESSAGE("05_01 at " << (fps > 0 ? fps : 30.0) << " fps, stride " << stride << " (" << rec.window_starts.size() << " windows, "
                                << N << " frames): max |library - tools|: local rotation matrix entries " << d_rot << ", root orientation "
                                << d_root << ", positions " << d_pos << " m, root translation " << d_tr << " m, root velocity " << d_vel
                                << " m/s");
            CHECK(d_rot < 5e-6);
            CHECK(d_root < 5e-6);
            CHECK(d_pos < 5e-6);
            CHECK(d_tr < 5e-6);
            CHECK(d_vel < 5e-6);
        }
    }
}
