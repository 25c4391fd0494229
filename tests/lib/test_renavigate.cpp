// renavigate.hpp: the re-navigating energy (reference §7.5) on the shipped model — zero at the motion it
// was made from, its gradient against central finite differences, Adam lowering it, and bad input.
#include <doctest/doctest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "nemf/nemf.hpp"
#include "nemf/renavigate.hpp"
#include "test_support.hpp"

namespace {

struct loaded_model {
    nemf_test::aligned_buffer bytes;
    nemf::model m;
    bool load(const std::string& path) {
        return nemf_test::read_file(path, bytes) && nemf::model::create(bytes.data(), bytes.size(), m).ok();
    }
};

std::vector<float> random_vector(std::mt19937& rng, std::size_t n, float sd) {
    std::normal_distribution<float> d(0.0f, sd);
    std::vector<float> v(n);
    for (float& x : v) x = d(rng);
    return v;
}

// A decoded motion and its re-navigating features.
struct reference_motion {
    std::uint32_t frames = 0, joints = 0;
    std::vector<float> local, orient, trans, pos, canon, cosines;
    nemf::renavigate_reference ref() const {
        nemf::renavigate_reference r;
        r.frames = frames;
        r.canonical_positions = canon.data();
        r.cosines = cosines.data();
        return r;
    }
    nemf::motion_view view() const {
        nemf::motion_view v;
        v.frames = frames;
        v.joints = joints;
        v.local_rotations = local.data();
        v.root_orientation = orient.data();
        v.root_translation = trans.data();
        v.positions = pos.data();
        return v;
    }
};

reference_motion decoded_reference(const nemf::model& m, const std::vector<float>& zl, const std::vector<float>& zg,
                                   std::uint32_t frames) {
    reference_motion t;
    t.frames = frames;
    t.joints = m.arch().num_joints;
    t.local.resize(std::size_t{frames} * t.joints * 9);
    t.orient.resize(std::size_t{frames} * 9);
    t.trans.resize(std::size_t{frames} * 3);
    t.pos.resize(std::size_t{frames} * t.joints * 3);
    nemf::motion_span s;
    s.frames = frames;
    s.joints = t.joints;
    s.local_rotations = t.local.data();
    s.root_orientation = t.orient.data();
    s.root_translation = t.trans.data();
    s.positions = t.pos.data();
    nemf_test::aligned_buffer ws(nemf::decode_window_size_bytes(m, frames));
    const float anchor[3] = {0.3f, 0.0f, -1.2f};
    nemf::result r = nemf::decode_window(m, zl.data(), zg.data(), 0, anchor, ws.data(), ws.size(), s);
    REQUIRE_MESSAGE(r.ok(), r.message);
    t.canon.resize(std::size_t{frames} * t.joints * 3);
    t.cosines.resize(frames);
    r = nemf::renavigate_features(m, t.view(), t.canon.data(), t.cosines.data());
    REQUIRE_MESSAGE(r.ok(), r.message);
    return t;
}

// A straight path of `frames` points from (x0, z0) along +x at `speed` m/s (y up: the up coordinate is 0).
std::vector<float> line_path(const nemf::model& m, std::uint32_t frames, float speed) {
    std::vector<float> p(std::size_t{frames} * 3, 0.0f);
    const std::uint32_t up = m.skeleton().up_axis, h0 = (up + 1) % 3, h1 = (up + 2) % 3;
    for (std::uint32_t f = 0; f < frames; ++f) {
        p[3 * f + h0] = 0.5f + speed * static_cast<float>(f) / m.arch().fps;
        p[3 * f + h1] = -0.2f;
    }
    return p;
}

std::string default_model_path() { return std::string(NEMF_SOURCE_DIR) + "/models/default.nemf"; }

}  // namespace

TEST_CASE("renavigate_energy is zero at the motion its reference and path come from, and positive elsewhere") {
    loaded_model lm;
    REQUIRE(lm.load(default_model_path()));
    const nemf::architecture& a = lm.m.arch();
    std::mt19937 rng(5);
    const auto zl = random_vector(rng, a.z_l_size, 1.0f), zg = random_vector(rng, a.z_g_size, 1.0f);
    const reference_motion ref = decoded_reference(lm.m, zl, zg, 64);
    nemf_test::aligned_buffer ws(nemf::renavigate_workspace_size_bytes(lm.m, 64, 64));
    REQUIRE(ws.size() > 0);
    const nemf::renavigate_options opt;
    float e = -1.0f;
    nemf::result r = nemf::renavigate_energy(lm.m, ref.trans.data(), 64, ref.ref(), opt, zl.data(), zg.data(), ws.data(),
                                             ws.size(), e, nullptr, nullptr);
    REQUIRE_MESSAGE(r.ok(), r.message);
    CHECK(std::fabs(e) <= 1e-5f);
    auto zl2 = zl;
    for (float& x : zl2) x += 0.3f;
    r = nemf::renavigate_energy(lm.m, ref.trans.data(), 64, ref.ref(), opt, zl2.data(), zg.data(), ws.data(), ws.size(), e,
                                nullptr, nullptr);
    REQUIRE(r.ok());
    CHECK(e > 1e-3f);
}

TEST_CASE("the re-navigating energy gradient matches central finite differences") {
    loaded_model lm;
    REQUIRE(lm.load(default_model_path()));
    const nemf::architecture& a = lm.m.arch();
    std::mt19937 rng(17);
    const auto zs_l = random_vector(rng, a.z_l_size, 1.0f), zs_g = random_vector(rng, a.z_g_size, 1.0f);
    const reference_motion ref = decoded_reference(lm.m, zs_l, zs_g, 80);
    const std::uint32_t F = 64;
    const std::vector<float> path = line_path(lm.m, F, 1.2f);
    std::vector<float> z_l = zs_l, z_g = random_vector(rng, a.z_g_size, 1.0f);
    const auto nl = random_vector(rng, a.z_l_size, 0.5f);
    for (std::size_t k = 0; k < z_l.size(); ++k) z_l[k] += nl[k];
    nemf_test::aligned_buffer ws(nemf::renavigate_workspace_size_bytes(lm.m, F, ref.frames));
    // The smooth terms (the two soft-DTW divergences) with a tight bound, each alone and together; then
    // the full energy, whose L1 trajectory term has kinks a finite difference can straddle, looser.
    nemf::renavigate_options pos_only, ang_only, smooth, full;
    pos_only.trajectory = 0.0f, pos_only.angle = 0.0f;
    ang_only.trajectory = 0.0f, ang_only.position = 0.0f;
    smooth.trajectory = 0.0f;
    const nemf::renavigate_options* passes[] = {&pos_only, &ang_only, &smooth, &full};
    for (int pass = 0; pass < 4; ++pass) {
        const nemf::renavigate_options& o = *passes[pass];
        const double tolerance = pass < 3 ? 1e-2 : 5e-2;
        std::vector<float> gl(a.z_l_size), gg(a.z_g_size);
        float e0 = 0.0f;
        nemf::result r = nemf::renavigate_energy(lm.m, path.data(), F, ref.ref(), o, z_l.data(), z_g.data(), ws.data(), ws.size(), e0,
                                                 gl.data(), gg.data());
        REQUIRE_MESSAGE(r.ok(), r.message);
        double gnorm = 0.0;
        for (float x : gl) gnorm += double(x) * x;
        for (float x : gg) gnorm += double(x) * x;
        gnorm = std::sqrt(gnorm);
        CAPTURE(pass);
        REQUIRE(gnorm > 1e-4);
        for (int dir = 0; dir < 6; ++dir) {
            std::vector<float> dl = random_vector(rng, a.z_l_size, 1.0f), dg = random_vector(rng, a.z_g_size, 1.0f);
            double dn = 0.0;
            for (std::size_t k = 0; k < dl.size(); ++k) dl[k] += float(gl[k] / gnorm * 8.0), dn += double(dl[k]) * dl[k];
            for (std::size_t k = 0; k < dg.size(); ++k) dg[k] += float(gg[k] / gnorm * 8.0), dn += double(dg[k]) * dg[k];
            dn = std::sqrt(dn);
            double analytic = 0.0;
            for (std::size_t k = 0; k < dl.size(); ++k) dl[k] = float(dl[k] / dn), analytic += double(gl[k]) * dl[k];
            for (std::size_t k = 0; k < dg.size(); ++k) dg[k] = float(dg[k] / dn), analytic += double(gg[k]) * dg[k];
            const float h = 2e-3f;
            float ep = 0.0f, em = 0.0f;
            std::vector<float> pl(z_l), pg(z_g), ml(z_l), mg(z_g);
            for (std::size_t k = 0; k < dl.size(); ++k) pl[k] += h * dl[k], ml[k] -= h * dl[k];
            for (std::size_t k = 0; k < dg.size(); ++k) pg[k] += h * dg[k], mg[k] -= h * dg[k];
            REQUIRE(nemf::renavigate_energy(lm.m, path.data(), F, ref.ref(), o, pl.data(), pg.data(), ws.data(), ws.size(), ep,
                                            nullptr, nullptr).ok());
            REQUIRE(nemf::renavigate_energy(lm.m, path.data(), F, ref.ref(), o, ml.data(), mg.data(), ws.data(), ws.size(), em,
                                            nullptr, nullptr).ok());
            const double fd = (double(ep) - double(em)) / (2.0 * h);
            CAPTURE(fd);
            CAPTURE(analytic);
            CHECK(std::fabs(fd - analytic) <= tolerance * gnorm);
        }
    }
}

TEST_CASE("renavigate lowers the energy and returns the best latents") {
    loaded_model lm;
    REQUIRE(lm.load(default_model_path()));
    const nemf::architecture& a = lm.m.arch();
    std::mt19937 rng(23);
    const auto zl = random_vector(rng, a.z_l_size, 1.0f), zg = random_vector(rng, a.z_g_size, 1.0f);
    const reference_motion ref = decoded_reference(lm.m, zl, zg, 64);
    const std::uint32_t F = 64;
    const std::vector<float> path = line_path(lm.m, F, 1.0f);
    std::vector<float> z_l = zl, z_g(a.z_g_size, 0.0f);
    nemf_test::aligned_buffer ws(nemf::renavigate_workspace_size_bytes(lm.m, F, ref.frames));
    nemf::renavigate_options opt;
    opt.max_iterations = 40;
    std::vector<float> log(64, -1.0f);
    opt.energy_log = log.data();
    opt.energy_log_capacity = static_cast<std::uint32_t>(log.size());
    nemf::solver_report rep;
    const nemf::result r = nemf::renavigate(lm.m, path.data(), F, ref.ref(), opt, z_l.data(), z_g.data(), ws.data(), ws.size(), rep);
    REQUIRE_MESSAGE(r.ok(), r.message);
    CHECK(rep.iterations == 40);
    CHECK(rep.reason == nemf::stop_reason::iterations);
    CHECK(rep.best_energy < 0.5f * rep.initial_energy);
    CHECK(log[0] == rep.initial_energy);
    CHECK(log[41] == -1.0f);
    float e = 0.0f;
    REQUIRE(nemf::renavigate_energy(lm.m, path.data(), F, ref.ref(), opt, z_l.data(), z_g.data(), ws.data(), ws.size(), e, nullptr,
                                    nullptr).ok());
    CHECK(e == rep.best_energy);
}

TEST_CASE("re-navigating refuses bad input with a message") {
    loaded_model lm;
    REQUIRE(lm.load(default_model_path()));
    const nemf::architecture& a = lm.m.arch();
    std::mt19937 rng(3);
    const auto zl = random_vector(rng, a.z_l_size, 1.0f), zg = random_vector(rng, a.z_g_size, 1.0f);
    const reference_motion ref = decoded_reference(lm.m, zl, zg, 32);
    const std::uint32_t F = 32;
    std::vector<float> path = line_path(lm.m, F, 1.0f);
    nemf_test::aligned_buffer ws(nemf::renavigate_workspace_size_bytes(lm.m, F, ref.frames));
    const nemf::renavigate_options opt;
    float e = 0.0f;
    auto energy = [&](const float* p, std::uint32_t frames, const nemf::renavigate_reference& rr, const nemf::renavigate_options& o,
                      std::size_t bytes) {
        return nemf::renavigate_energy(lm.m, p, frames, rr, o, zl.data(), zg.data(), ws.data(), bytes, e, nullptr, nullptr);
    };
    CHECK(energy(nullptr, F, ref.ref(), opt, ws.size()).code == nemf::status::null_argument);
    CHECK(energy(path.data(), 0, ref.ref(), opt, ws.size()).code == nemf::status::bad_argument);
    CHECK(energy(path.data(), a.clip_length + 1, ref.ref(), opt, ws.size()).code == nemf::status::bad_argument);
    CHECK(energy(path.data(), F, ref.ref(), opt, ws.size() / 2).code == nemf::status::buffer_too_small);
    nemf::renavigate_reference empty = ref.ref();
    empty.frames = 0;
    CHECK(energy(path.data(), F, empty, opt, ws.size()).code == nemf::status::bad_argument);
    nemf::renavigate_reference no_cos = ref.ref();
    no_cos.cosines = nullptr;
    CHECK(energy(path.data(), F, no_cos, opt, ws.size()).code == nemf::status::null_argument);
    nemf::renavigate_options bad = opt;
    bad.gamma = 0.0f;
    CHECK(energy(path.data(), F, ref.ref(), bad, ws.size()).code == nemf::status::bad_argument);
    bad = opt;
    bad.position = std::nanf("");
    CHECK(energy(path.data(), F, ref.ref(), bad, ws.size()).code == nemf::status::bad_argument);
    const std::uint32_t h = (lm.m.skeleton().up_axis + 1) % 3;
    path[3 * 7 + h] = std::nanf("");
    const nemf::result r = energy(path.data(), F, ref.ref(), opt, ws.size());
    CHECK(r.code == nemf::status::non_finite_input);
    CHECK(std::string(r.message).find("path point 7") != std::string::npos);
    // renavigate_features: the reference must match the model and carry positions.
    std::vector<float> canon(ref.canon.size()), cosines(ref.frames);
    nemf::motion_view v = ref.view();
    v.positions = nullptr;
    CHECK(nemf::renavigate_features(lm.m, v, canon.data(), cosines.data()).code == nemf::status::null_argument);
    v = ref.view();
    v.joints = a.num_joints - 1;
    CHECK(nemf::renavigate_features(lm.m, v, canon.data(), cosines.data()).code == nemf::status::bad_argument);
    auto bad_trans = ref.trans;
    bad_trans[4] = std::nanf("");
    v = ref.view();
    v.root_translation = bad_trans.data();
    CHECK(nemf::renavigate_features(lm.m, v, canon.data(), cosines.data()).code == nemf::status::non_finite_input);
}
