// Tests of tools/motion/motion_prep.hpp: Euler channel order, resampling, the CMU helper joints,
// exact subset folding (FK of the subset reproduces the full skeleton's world positions), the
// unit factor, the encoder features and their normalisation statistics.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <string>
#include <system_error>
#include <vector>

#include "motion/bvh.hpp"
#include "motion/motion_prep.hpp"
#include "nemf/skeleton.hpp"

namespace mo = nemf::motion;

#ifndef NEMF_SHARED_DIR
#define NEMF_SHARED_DIR "../shared"
#endif

namespace {

const double pi = 3.14159265358979323846;

std::string mocap(const char* rel) { return std::string(NEMF_SHARED_DIR) + "/data/mocap/" + rel; }
bool shared_present() {
    std::error_code ec;
    return std::filesystem::is_directory(mocap("cmu_mb"), ec);
}
std::vector<std::string> cmu_files() {
    std::vector<std::string> out;
    std::error_code ec;
    for (std::filesystem::directory_iterator it(mocap("cmu_mb"), ec), end; !ec && it != end; it.increment(ec))
        if (it->path().extension() == ".bvh") out.push_back(it->path().string());
    std::sort(out.begin(), out.end());
    return out;
}
#define REQUIRE_SHARED()                                                          \
    if (!shared_present()) {                                                      \
        MESSAGE("skipped: no " NEMF_SHARED_DIR "/data/mocap (set NEMF_SHARED_DIR)"); \
        return;                                                                   \
    }

// Explicit axis rotations, written out independently of motion_prep.hpp.
void rx(double d, double* m) {
    const double a = d * pi / 180, c = std::cos(a), s = std::sin(a);
    const double r[9] = {1, 0, 0, 0, c, -s, 0, s, c};
    std::copy(r, r + 9, m);
}
void ry(double d, double* m) {
    const double a = d * pi / 180, c = std::cos(a), s = std::sin(a);
    const double r[9] = {c, 0, s, 0, 1, 0, -s, 0, c};
    std::copy(r, r + 9, m);
}
void rz(double d, double* m) {
    const double a = d * pi / 180, c = std::cos(a), s = std::sin(a);
    const double r[9] = {c, -s, 0, s, c, 0, 0, 0, 1};
    std::copy(r, r + 9, m);
}
double max_diff(const double* a, const double* b, std::size_t n) {
    double e = 0;
    for (std::size_t i = 0; i < n; ++i) e = std::max(e, std::fabs(a[i] - b[i]));
    return e;
}

const char* const two_joints =
    "HIERARCHY\nROOT Root\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n"
    " JOINT Child\n {\n  OFFSET 1 2 3\n  CHANNELS 3 Xrotation Zrotation Yrotation\n  End Site\n  {\n   OFFSET 0 1 0\n  }\n }\n}\n"
    "MOTION\nFrames: 1\nFrame Time: 0.0333333\n"
    "5 6 7 30 -40 50 10 20 -70\n";

bool load(const char* rel, mo::bvh_clip& c) {
    const mo::bvh_result r = mo::read_bvh_file(mocap(rel), c);
    INFO(r.message);
    CHECK(r.ok);
    return r.ok;
}

}  // namespace

TEST_CASE("Euler channels become rotations in the file's channel order (column vectors)") {
    mo::bvh_clip c;
    REQUIRE(mo::parse_bvh(two_joints, c).ok);
    mo::pose_sequence s;
    REQUIRE(mo::to_pose_sequence(c, s).ok);
    CHECK(s.fps == 30.0);  // 0.0333333 snaps to 30
    double a[9], b[9], ab[9], abc[9];
    rz(30, a), ry(-40, b), mo::m3::mul(a, b, ab), rx(50, a), mo::m3::mul(ab, a, abc);  // Z Y X
    CHECK(max_diff(s.rot(0, 0), abc, 9) < 1e-15);
    rx(10, a), rz(20, b), mo::m3::mul(a, b, ab), ry(-70, a), mo::m3::mul(ab, a, abc);  // X Z Y
    CHECK(max_diff(s.rot(0, 1), abc, 9) < 1e-15);
    CHECK(s.trans(0, 0)[0] == 5.0);
    CHECK(s.trans(0, 0)[2] == 7.0);
    CHECK(s.trans(0, 1)[1] == 2.0);  // no position channels: the OFFSET
    // Zrotation 90 maps +x to +y.
    double m[9], v[3];
    const double x[3] = {1, 0, 0};
    mo::m3::axis_rotation(2, 90.0, m);
    mo::m3::apply(m, x, v);
    CHECK(std::fabs(v[1] - 1.0) < 1e-15);
}

TEST_CASE("frame rate snapping and resampling: slerp rotations, linear translations, t = i / fps") {
    CHECK(mo::frame_rate(0.0083333) == 120.0);
    CHECK(mo::frame_rate(1.0 / 24.0) == 24.0);
    CHECK(std::fabs(mo::frame_rate(0.0105) - 95.238095238) < 1e-6);  // not within 0.1% of 95
    mo::pose_sequence s;
    s.skel.names = {"a", "b"};
    s.skel.parents = {-1, 0};
    s.skel.offsets = {0, 0, 0, 1, 0, 0};
    s.fps = 60.0;
    s.frames = 2;
    s.rotations.resize(2 * 2 * 9);
    s.translations.assign(2 * 2 * 3, 0.0);
    mo::m3::identity(s.rot(0, 0)), mo::m3::identity(s.rot(1, 0));
    rz(0, s.rot(0, 1)), rz(90, s.rot(1, 1));
    s.trans(1, 0)[0] = 1.0;
    mo::pose_sequence r;
    REQUIRE(mo::resample(s, 120.0, r).ok);
    REQUIRE(r.frames == 3);
    double h[9];
    rz(45, h);
    CHECK(max_diff(r.rot(1, 1), h, 9) < 1e-14);
    CHECK(std::fabs(r.trans(1, 0)[0] - 0.5) < 1e-15);
    CHECK(max_diff(r.rot(2, 1), s.rot(1, 1), 9) == 0.0);
    // Shortest arc: 350 degrees is -10, so the midpoint is -5, not 175.
    rz(350, s.rot(1, 1));
    REQUIRE(mo::resample(s, 120.0, r).ok);
    rz(-5, h);
    CHECK(max_diff(r.rot(1, 1), h, 9) < 1e-14);
    // 120 -> 30 on 10 frames: t = 0, 1/30, 2/30 s are source frames 0, 4, 8, copied exactly.
    mo::pose_sequence t;
    t.skel = s.skel;
    t.fps = 120.0;
    t.frames = 10;
    t.rotations.resize(10 * 2 * 9);
    t.translations.assign(10 * 2 * 3, 0.0);
    for (std::size_t f = 0; f < 10; ++f) {
        rz(static_cast<double>(f) * 3.0, t.rot(f, 0));
        rx(static_cast<double>(f) * 7.0, t.rot(f, 1));
        t.trans(f, 0)[1] = static_cast<double>(f);
    }
    REQUIRE(mo::resample(t, 30.0, r).ok);
    REQUIRE(r.frames == 3);
    for (std::size_t i = 0; i < 3; ++i) {
        CHECK(max_diff(r.rot(i, 1), t.rot(4 * i, 1), 9) == 0.0);
        CHECK(r.trans(i, 0)[1] == static_cast<double>(4 * i));
    }
    // 120 -> 45: x = 8/3 lands between frames 2 and 3, u = 2/3.
    REQUIRE(mo::resample(t, 45.0, r).ok);
    CHECK(r.frames == 4);  // duration 0.075 s: t = 0, 1/45, 2/45, 3/45
    rx(7.0 * 8.0 / 3.0, h);
    CHECK(max_diff(r.rot(1, 1), h, 9) < 1e-14);
    CHECK(std::fabs(r.trans(1, 0)[1] - 8.0 / 3.0) < 1e-14);
}

TEST_CASE("CMU helpers: LHipJoint, RHipJoint, LeftShoulder, RightShoulder are zero-offset and never animated") {
    REQUIRE_SHARED();
    const std::vector<std::string> files = cmu_files();
    REQUIRE(files.size() == 78);
    double lowerback = 0, neck = 0;
    for (const std::string& f : files) {
        mo::bvh_clip c;
        REQUIRE(mo::read_bvh_file(f, c).ok);
        for (const char* h : {"LHipJoint", "RHipJoint", "LeftShoulder", "RightShoulder", "LowerBack", "Neck"}) {
            const int j = c.find(h);
            REQUIRE(j >= 0);
            const mo::bvh_joint& jt = c.joints[static_cast<std::size_t>(j)];
            CHECK(jt.offset[0] == 0.0);
            CHECK(jt.offset[1] == 0.0);
            CHECK(jt.offset[2] == 0.0);
            double mx = 0;
            for (std::size_t fr = 1; fr < c.num_frames; ++fr)
                for (std::size_t k = 0; k < jt.channels.size(); ++k)
                    mx = std::max(mx, std::fabs(c.frame(fr)[jt.first_channel + k]));
            if (std::string(h) == "LowerBack") {
                lowerback = std::max(lowerback, mx);
            } else if (std::string(h) == "Neck") {
                neck = std::max(neck, mx);
            } else {
                INFO(f << " " << h);
                CHECK(mx == 0.0);
            }
        }
    }
    MESSAGE("max |Euler angle| over cmu_mb (frames 1+): LowerBack " << lowerback << " deg, Neck " << neck << " deg");
    CHECK(lowerback > 10.0);
    CHECK(neck > 10.0);
}

TEST_CASE("the subset's FK reproduces the original world positions of the kept joints") {
    REQUIRE_SHARED();
    double worst_units = 0, worst_core = 0;
    for (const char* rel : {"cmu_mb/02_01.bvh", "cmu_mb/05_06.bvh", "cmu_mb/09_01.bvh"}) {
        mo::bvh_clip c;
        if (!load(rel, c)) continue;
        mo::pose_sequence full, sub;
        REQUIRE(mo::to_pose_sequence(c, full).ok);
        mo::drop_frames(full, 1);
        const mo::prep_result r = mo::select_joints(full, mo::cmu_subset(), sub);
        INFO(r.message);
        REQUIRE(r.ok);
        REQUIRE(sub.joints() == 21);
        std::vector<double> pf, ps;
        mo::world_positions(full, pf);
        mo::world_positions(sub, ps);
        for (std::size_t f = 0; f < full.frames; ++f)
            for (std::size_t k = 0; k < sub.joints(); ++k) {
                const std::size_t j = static_cast<std::size_t>(full.skel.find(sub.skel.names[k]));
                worst_units = std::max(worst_units, max_diff(&pf[(f * full.joints() + j) * 3], &ps[(f * sub.joints() + k) * 3], 3));
            }
        // The core's float FK on the subset (metres, root-free) against the double features.
        mo::prepared_clip p;
        REQUIRE(mo::prepare_cmu(c, p).ok);
        const std::size_t J = p.poses.joints();
        std::vector<std::int32_t> parents(p.poses.skel.parents.begin(), p.poses.skel.parents.end());
        std::vector<float> off(p.poses.skel.offsets.begin(), p.poses.skel.offsets.end()), local(J * 9), global(J * 9), pos(J * 3);
        const mo::feature_array* rotmat = p.features.find("rotmat");
        const mo::feature_array* fpos = p.features.find("pos");
        REQUIRE(rotmat);
        REQUIRE(fpos);
        for (std::size_t f = 0; f < p.features.frames; ++f) {
            for (std::size_t i = 0; i < J * 9; ++i) local[i] = static_cast<float>(rotmat->data[f * J * 9 + i]);
            nemf::fk::forward_kinematics(parents.data(), off.data(), static_cast<std::uint32_t>(J), local.data(), global.data(), pos.data());
            for (std::size_t i = 0; i < J * 3; ++i)
                worst_core = std::max(worst_core, std::fabs(static_cast<double>(pos[i]) - fpos->data[f * J * 3 + i]));
        }
    }
    MESSAGE("subset vs full skeleton world positions, max abs error: " << worst_units << " CMU units ("
                                                                       << worst_units * mo::cmu_unit_to_metres << " m)");
    MESSAGE("core float FK vs double features, max abs error: " << worst_core << " m");
    CHECK(worst_units < 1e-9);
    CHECK(worst_core < 1e-5);
}

TEST_CASE("dropping an animated zero-offset joint with offset children is refused (LowerBack, Neck)") {
    REQUIRE_SHARED();
    mo::bvh_clip c;
    if (!load("cmu_mb/02_01.bvh", c)) return;
    mo::pose_sequence full, sub;
    REQUIRE(mo::to_pose_sequence(c, full).ok);
    mo::drop_frames(full, 1);
    for (const char* animated : {"LowerBack", "Neck"}) {
        std::vector<std::string> keep = mo::cmu_subset();
        keep.erase(std::find(keep.begin(), keep.end(), animated));
        const mo::prep_result r = mo::select_joints(full, keep, sub);
        INFO(r.message);
        CHECK(!r.ok);
        CHECK(r.message.find(std::string("keep '") + animated + "'") != std::string::npos);
    }
    // One kept joint may sit below the clip's root (the joints above it are folded into it: Bandai Namco's
    // joint_Root), but only one: a second joint without a kept ancestor is refused, as is a child before its parent.
    std::vector<std::string> leg_root = {"LeftLeg", "LeftFoot"};
    CHECK(mo::select_joints(full, leg_root, sub).ok);
    std::vector<std::string> two_roots = {"LeftLeg", "RightLeg"};
    CHECK(mo::select_joints(full, two_roots, sub).message.find("no kept ancestor") != std::string::npos);
    std::vector<std::string> child_first = {"Hips", "LeftFoot", "LeftUpLeg"};
    CHECK(mo::select_joints(full, child_first, sub).message.find("listed before its parent") != std::string::npos);
    std::vector<std::string> missing = {"Hips", "Tail"};
    CHECK(!mo::select_joints(full, missing, sub).ok);
}

TEST_CASE("unit factor 0.0254/0.45 m per CMU unit gives human leg lengths and hip heights") {
    REQUIRE_SHARED();
    double lo = 1e9, hi = 0, hip_lo = 1e9, hip_hi = 0;
    for (const std::string& f : cmu_files()) {
        mo::bvh_clip c;
        REQUIRE(mo::read_bvh_file(f, c).ok);
        double leg = 0;  // hip joint -> knee -> ankle
        for (const char* n : {"LeftLeg", "LeftFoot"}) {
            const double* o = c.joints[static_cast<std::size_t>(c.find(n))].offset;
            leg += std::sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
        }
        lo = std::min(lo, leg * mo::cmu_unit_to_metres);
        hi = std::max(hi, leg * mo::cmu_unit_to_metres);
        const std::string stem = std::filesystem::path(f).stem().string();
        if (stem.rfind("07_", 0) == 0 || stem == "02_01" || stem == "05_01" || stem == "06_01") {  // level walks
            std::vector<double> y;
            for (std::size_t fr = 1; fr < c.num_frames; ++fr) y.push_back(c.frame(fr)[1] * mo::cmu_unit_to_metres);
            std::nth_element(y.begin(), y.begin() + static_cast<std::ptrdiff_t>(y.size() / 2), y.end());
            hip_lo = std::min(hip_lo, y[y.size() / 2]);
            hip_hi = std::max(hip_hi, y[y.size() / 2]);
        }
    }
    MESSAGE("leg (hip to ankle) " << lo << " .. " << hi << " m; median Hips height in level walks " << hip_lo << " .. "
                                  << hip_hi << " m");
    CHECK(lo > 0.75);
    CHECK(hi < 0.95);
    CHECK(hip_lo > 0.8);
    CHECK(hip_hi < 1.1);
}

TEST_CASE("features of a walk: shapes, root factored out, invariants, contacts, statistics") {
    REQUIRE_SHARED();
    mo::bvh_clip c, c2;
    if (!load("cmu_mb/02_01.bvh", c) || !load("cmu_mb/09_01.bvh", c2)) return;
    mo::prepared_clip p, p2;
    mo::prep_result r = mo::prepare_cmu(c, p);
    INFO(r.message);
    REQUIRE(r.ok);
    REQUIRE(mo::prepare_cmu(c2, p2).ok);
    const mo::motion_features& F = p.features;
    const std::size_t T = F.frames, J = 21;
    CHECK(T == 86);  // 343 frames after the T-pose: 342 / 120 s -> floor(85.5) + 1
    CHECK(F.fps == 30.0);
    REQUIRE(F.arrays.size() == mo::feature_keys().size());
    for (std::size_t k = 0; k < F.arrays.size(); ++k) {
        CHECK(F.arrays[k].name == mo::feature_keys()[k]);
        CHECK(F.arrays[k].data.size() == T * F.arrays[k].per_frame());
    }
    CHECK(F.find("pos")->per_frame() == J * 3);
    CHECK(F.find("contacts")->per_frame() == 8);
    const auto& pos = F.find("pos")->data;
    const auto& gx = F.find("global_xform")->data;
    const auto& rot6d = F.find("rot6d")->data;
    const auto& rotmat = F.find("rotmat")->data;
    const auto& ang = F.find("angular")->data;
    const auto& vel = F.find("velocity")->data;
    const auto& trans = F.find("trans")->data;
    const auto& height = F.find("height")->data;
    const double id6[6] = {1, 0, 0, 0, 1, 0};
    for (std::size_t f = 0; f < T; ++f) {
        CHECK(max_diff(&pos[f * J * 3], id6 + 1, 3) == 0.0);  // root at the origin
        CHECK(max_diff(&gx[f * J * 6], id6, 6) == 0.0);       // root rotation factored out
        CHECK(max_diff(&ang[f * J * 3], id6 + 1, 3) == 0.0);
        CHECK(height[f * J] == trans[f * 3 + 1]);             // y up: the root's height is trans.y
        for (std::size_t j = 0; j < J; ++j)
            CHECK(max_diff(&rot6d[(f * J + j) * 6], &rotmat[(f * J + j) * 9], 6) == 0.0);  // rows-6D
    }
    // Central difference in the middle, one-sided at the ends.
    const double dt = 1.0 / 30.0;
    CHECK(std::fabs(vel[5 * J * 3 + 7] - (pos[6 * J * 3 + 7] - pos[4 * J * 3 + 7]) / (2 * dt)) < 1e-12);
    CHECK(std::fabs(vel[7] - (pos[J * 3 + 7] - pos[7]) / dt) < 1e-12);
    // A walk: feet are planted part of the time, hands and knees never touch the floor.
    const auto& con = F.find("contacts")->data;
    double feet = 0, other = 0;
    for (std::size_t f = 0; f < T; ++f) {
        for (int k = 0; k < 4; ++k) feet += con[f * 8 + static_cast<std::size_t>(k)];
        for (int k = 4; k < 8; ++k) other += con[f * 8 + static_cast<std::size_t>(k)];
    }
    MESSAGE("02_01: floor " << F.floor_height << " m, foot contact fraction " << feet / (4.0 * static_cast<double>(T)));
    CHECK(feet / (4.0 * static_cast<double>(T)) > 0.05);
    CHECK(feet / (4.0 * static_cast<double>(T)) < 0.8);
    CHECK(other == 0.0);

    mo::feature_stats st;
    REQUIRE(mo::normalisation_stats({&p.features, &p2.features}, st).ok);
    REQUIRE(st.mean.size() == F.arrays.size());
    const mo::feature_array& sd_pos = st.std[4];
    const mo::feature_array& mean_gx = st.mean[5];
    REQUIRE(sd_pos.name == "pos");
    CHECK(sd_pos.data[0] == 1.0);  // exactly-zero std (root position) becomes 1
    CHECK(sd_pos.data[4] != 1.0);
    CHECK(max_diff(mean_gx.data.data(), id6, 6) == 0.0);
    // Mean over both clips' frames by hand for one channel.
    double sum = 0;
    for (const mo::motion_features* x : {&p.features, &p2.features})
        for (std::size_t f = 0; f < x->frames; ++f) sum += x->find("velocity")->data[f * J * 3 + 10];
    CHECK(std::fabs(st.mean[6].data[10] - sum / static_cast<double>(p.features.frames + p2.features.frames)) < 1e-12);
}

TEST_CASE("angular velocity of a constant-rate rotation is the rate about its axis") {
    mo::pose_sequence s;
    s.skel.names = {"root", "a", "b"};
    s.skel.parents = {-1, 0, 1};
    s.skel.offsets = {0, 0, 0, 0, 1, 0, 0, 1, 0};
    s.fps = 30.0;
    s.frames = 10;
    s.rotations.resize(10 * 3 * 9);
    s.translations.assign(10 * 3 * 3, 0.0);
    for (std::size_t f = 0; f < 10; ++f) {
        rx(static_cast<double>(f) * 5.0, s.rot(f, 0));                    // root: factored out
        rz(static_cast<double>(f) * 180.0 / pi / 30.0, s.rot(f, 1));      // 1 rad/s about z
        mo::m3::identity(s.rot(f, 2));
    }
    mo::motion_features F;
    mo::feature_options o;
    o.contact_joints = {"b"};
    o.contact_heights = {0.1};
    o.floor_joints = {"b"};
    REQUIRE(mo::compute_features(s, F, o).ok);
    const auto& ang = F.find("angular")->data;
    for (std::size_t f = 1; f + 1 < 10; ++f) {
        CHECK(std::fabs(ang[(f * 3 + 1) * 3 + 2] - 1.0) < 2e-4);  // sin(w dt) / (w dt)
        CHECK(std::fabs(ang[(f * 3 + 1) * 3 + 0]) < 1e-12);
        CHECK(std::fabs(ang[(f * 3 + 2) * 3 + 2]) < 1e-12);
    }
    // pos of b: rotated offsets, root-free.
    const auto& pos = F.find("pos")->data;
    CHECK(std::fabs(pos[(9 * 3 + 2) * 3 + 0] + std::sin(9.0 / 30.0)) < 1e-12);
}

TEST_CASE("folding a constant joint with an offset and a rotation is exact; an animated one is refused") {
    // root -> helper (offset (1,2,3), constant rotation) -> child (offset (0,1,0), animated) -> tip.
    mo::pose_sequence s;
    s.skel.names = {"root", "helper", "child", "tip"};
    s.skel.parents = {-1, 0, 1, 2};
    s.skel.offsets = {0, 0, 0, 1, 2, 3, 0, 1, 0, 0.5, 0, 0};
    s.fps = 30.0;
    s.frames = 5;
    s.rotations.resize(5 * 4 * 9);
    s.translations.resize(5 * 4 * 3);
    for (std::size_t f = 0; f < 5; ++f) {
        const double t = static_cast<double>(f);
        double a[9], b[9];
        rz(10 * t, a), rx(5 * t, b), mo::m3::mul(a, b, s.rot(f, 0));
        ry(33, a), rz(-12, b), mo::m3::mul(a, b, s.rot(f, 1));
        rx(20 * t, s.rot(f, 2));
        ry(7 * t, s.rot(f, 3));
        for (std::size_t j = 0; j < 4; ++j)
            for (int c = 0; c < 3; ++c) s.trans(f, j)[c] = s.skel.offsets[3 * j + static_cast<std::size_t>(c)];
        s.trans(f, 0)[0] = t, s.trans(f, 0)[1] = 2 * t;
    }
    mo::pose_sequence sub;
    REQUIRE(mo::select_joints(s, {"root", "child", "tip"}, sub).ok);
    std::vector<double> pf, ps;
    mo::world_positions(s, pf);
    mo::world_positions(sub, ps);
    double e = 0;
    for (std::size_t f = 0; f < 5; ++f)
        for (std::size_t k = 0; k < 3; ++k) e = std::max(e, max_diff(&pf[(f * 4 + k + (k > 0)) * 3], &ps[(f * 3 + k) * 3], 3));
    MESSAGE("constant helper folded: max world position error " << e);
    CHECK(e < 1e-12);
    // The same helper animated: its child's offset would change, so it must be kept.
    rz(1.0, s.rot(3, 1));
    const mo::prep_result r = mo::select_joints(s, {"root", "child", "tip"}, sub);
    CHECK(!r.ok);
    CHECK(r.message.find("keep 'helper'") != std::string::npos);
}

// --first-frame auto (motion_prep.hpp first_frame_is_rest, the twin of nemf_tools.motion's; the Python test runs it
// over every clip): the CMU T-pose frame qualifies, a captured frame does not.
TEST_CASE("first_frame_is_rest: CMU T-pose frames yes, captured first frames no; prepare() keeps them") {
    if (!shared_present()) return;
    mo::bvh_clip c;
    REQUIRE(mo::read_bvh_file(mocap("cmu_mb/05_01.bvh"), c));
    CHECK(mo::first_frame_is_rest(c));
    mo::prepared_clip with, without, kept;
    REQUIRE(mo::prepare(c, mo::cmu_map(), with));
    CHECK(with.dropped_first_frame);
    mo::bvh_clip cut = c;  // the same clip without its T-pose frame
    cut.motion.erase(cut.motion.begin(), cut.motion.begin() + static_cast<std::ptrdiff_t>(c.num_channels()));
    cut.num_frames -= 1;
    CHECK(!mo::first_frame_is_rest(cut));
    REQUIRE(mo::prepare(cut, mo::cmu_map(), without));
    CHECK(!without.dropped_first_frame);
    CHECK(without.poses.frames == with.poses.frames);  // 120 -> 30 fps: the same frames either way
    CHECK(without.poses.rotations == with.poses.rotations);
    REQUIRE(mo::prepare(c, mo::cmu_map(), kept, 30.0, mo::first_frame::motion));
    CHECK(!kept.dropped_first_frame);
    mo::bvh_clip b;
    const std::string bandai = mocap("bandai/dataset-1/dataset-1_walk_normal_001.bvh");
    if (mo::read_bvh_file(bandai, b)) CHECK(!mo::first_frame_is_rest(b));
}

#if __has_include(<nlohmann/json.hpp>)
#include "motion/skeleton_map_json.hpp"
// cmu_map() (the tools' map for blobs without SMAP) is models/maps/cmu_cgspeed.json, field by field.
TEST_CASE("cmu_map() is models/maps/cmu_cgspeed.json; the Bandai Namco map reads a Bandai clip") {
    mo::skeleton_map j, b;
    REQUIRE(mo::read_skeleton_map_file(std::string(NEMF_SOURCE_DIR) + "/models/maps/cmu_cgspeed.json", j));
    const mo::skeleton_map c = mo::cmu_map();
    CHECK(j.name == c.name);
    CHECK(j.unit_to_metres == c.unit_to_metres);
    CHECK(j.up_axis == c.up_axis);
    CHECK(j.model == c.model);
    CHECK(j.source == c.source);
    CHECK(j.contacts == c.contacts);
    CHECK(j.feet == c.feet);
    CHECK(j.has_mirror == c.has_mirror);
    CHECK(j.mirror_pairs == c.mirror_pairs);
    CHECK(j.untwist == c.untwist);
    REQUIRE(mo::read_skeleton_map_file(std::string(NEMF_SOURCE_DIR) + "/models/maps/bandai_namco.json", b));
    CHECK(!b.has_mirror);
    if (!shared_present()) return;
    mo::bvh_clip clip;
    if (!mo::read_bvh_file(mocap("bandai/dataset-1/dataset-1_walk_normal_001.bvh"), clip)) return;
    mo::prepared_clip p;
    REQUIRE(mo::prepare(clip, b, p));
    CHECK(p.poses.skel.names.size() == 21);
    CHECK(p.poses.skel.names[0] == "Hips");
    CHECK(p.poses.frames == clip.num_frames);
    CHECK(p.poses.trans(0, 0)[1] == doctest::Approx(clip.frame(0)[7] * 0.01));  // Hips Yposition, cm -> m
    mo::prepared_clip mirrored;
    CHECK(!mo::mirror_prepared(p, mirrored));  // the map has no mirror plane
}
#endif
