// Clips of any length: Euler extraction for all six orders, windowed encode/decode
// with blended seams on a validation clip of the shipped model, the output BVH, seam smoothness and
// frame-rate independence of the joint speed.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "motion/bvh.hpp"
#include "motion/inbetween_tool.hpp"
#include "motion/motion_prep.hpp"
#include "motion/reconstruct.hpp"
#include "nemf/nemf.hpp"
#include "shipped_clip.hpp"
#include "test_support.hpp"

using namespace nemf::motion;
using nemf_test::load_model_and_clip;

namespace {
double mat_diff(const double* a, const double* b) {
    double m = 0;
    for (int k = 0; k < 9; ++k) m = std::fmax(m, std::fabs(a[k] - b[k]));
    return m;
}
bool file_exists(const std::string& p) { return std::ifstream(p).good(); }

// Mean joint speed (world, m/s) in the output frames within 2 model frames of the window boundaries
// (each window's first and last frame and the middle of each overlap, where a hard cut switches),
// against the clip's mean; returns near / all.
double seam_ratio(const reconstruction& rec, double& near, double& all) {
    const std::size_t J = rec.joints;
    std::vector<double> w;
    rec.world_positions(w);
    all = mean_joint_speed(w, rec.frames, J, rec.fps);
    double s = 0;
    std::size_t n = 0;
    std::vector<long long> bounds;
    const std::size_t K = rec.window_starts.size();
    for (std::size_t k = 0; k < K; ++k) {
        if (k > 0) bounds.push_back(rec.window_starts[k]);
        if (k + 1 < K) {
            bounds.push_back(rec.window_starts[k] + rec.window_frames - 1);
            bounds.push_back((rec.window_starts[k + 1] + rec.window_starts[k] + rec.window_frames - 1) / 2);
        }
    }
    const double per_model_frame = rec.fps / 30.0;
    for (long long b : bounds) {
        const long long c = std::llround(double(b) * per_model_frame);
        const long long r = std::llround(2.0 * per_model_frame);
        for (long long i = c - r; i < c + r; ++i)
            if (i >= 0 && i + 1 < static_cast<long long>(rec.frames)) {
                s += mean_joint_speed(w, rec.frames, J, rec.fps, std::size_t(i), std::size_t(i + 1));
                ++n;
            }
    }
    near = n ? s / double(n) : 0.0;
    return all > 0 ? near / all : 0.0;
}

// Mean joint acceleration (|p[i+1] - 2 p[i] + p[i-1]| fps^2) at the frames nearest the window
// boundaries against the clip's mean: a pop is a spike here even when the speed barely moves.
double seam_accel_ratio(const reconstruction& rec) {
    const std::size_t J = rec.joints;
    std::vector<double> w;
    rec.world_positions(w);
    auto acc = [&](std::size_t i) {
        double s = 0;
        for (std::size_t j = 0; j < J; ++j) {
            double d2 = 0;
            for (int c = 0; c < 3; ++c) {
                const double d = w[((i + 1) * J + j) * 3 + c] - 2 * w[(i * J + j) * 3 + c] + w[((i - 1) * J + j) * 3 + c];
                d2 += d * d;
            }
            s += std::sqrt(d2) * rec.fps * rec.fps;
        }
        return s / double(J);
    };
    double all = 0;
    for (std::size_t i = 1; i + 1 < rec.frames; ++i) all += acc(i);
    all /= double(rec.frames - 2);
    double near = 0;
    std::size_t n = 0;
    const std::size_t K = rec.window_starts.size();
    for (std::size_t k = 0; k + 1 < K; ++k) {
        const double mid = 0.5 * double(rec.window_starts[k + 1] + rec.window_starts[k] + rec.window_frames - 1);
        const long long c = std::llround(mid * rec.fps / 30.0);
        for (long long i = c - 1; i <= c; ++i)
            if (i >= 1 && i + 1 < static_cast<long long>(rec.frames)) {
                near += acc(std::size_t(i));
                ++n;
            }
    }
    return n && all > 0 ? near / double(n) / all : 0.0;
}

// The ground truth in a reconstruction's shape (same frames, windows), for the same measurements.
reconstruction ground_truth_like(const reconstruction& rec, const prepared_clip& prep) {
    reconstruction gt = rec;
    const std::size_t J = rec.joints;
    const auto* pos = prep.features.find("pos");
    const auto* tr = prep.features.find("trans");
    for (std::size_t i = 0; i < gt.frames && i < prep.features.frames; ++i) {
        for (std::size_t k = 0; k < J * 3; ++k) gt.pos[i * J * 3 + k] = pos->data[i * J * 3 + k];
        for (int k = 0; k < 9; ++k) gt.root_rot[i * 9 + k] = prep.poses.rot(i, 0)[k];
        for (int k = 0; k < 3; ++k) gt.trans[i * 3 + k] = tr->data[i * 3 + k];
    }
    return gt;
}
}  // namespace

TEST_CASE("matrix_to_euler: Euler -> matrix -> Euler -> matrix for all six orders, gimbal lock included") {
    const int orders[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
    double worst = 0, worst_angle = 0;
    unsigned seed = 12345;
    auto rnd = [&seed]() {
        seed = seed * 1103515245u + 12345u;
        return double((seed >> 8) & 0xffff) / 65535.0;
    };
    for (const auto& o : orders) {
        for (int n = 0; n < 2000; ++n) {
            double e[3] = {360 * rnd() - 180, 180 * rnd() - 90, 360 * rnd() - 180};
            if (n < 8) e[1] = (n % 2 ? 90.0 : -90.0) - (n / 2) * 1e-7;  // at and next to gimbal lock
            double R[9], R2[9], e2[3];
            euler_to_matrix(o, e, R);
            matrix_to_euler(R, o, e2);
            euler_to_matrix(o, e2, R2);
            worst = std::fmax(worst, mat_diff(R, R2));
            if (std::fabs(e[1]) < 89.0) {  // away from the lock the angles themselves come back
                for (int k = 0; k < 3; ++k) {
                    double d = std::fabs(e[k] - e2[k]);
                    d = std::fmin(d, 360.0 - d);
                    worst_angle = std::fmax(worst_angle, d);
                }
            }
        }
    }
    MESSAGE("Euler round trips, 6 orders x 2000: max matrix difference " << worst << ", max angle difference "
                                                                          << worst_angle << " deg (|a2| < 89)");
    CHECK(worst < 1e-6);
    CHECK(worst_angle < 1e-6);
}

TEST_CASE("window starts and weights") {
    CHECK(window_starts(100, 128, 64) == std::vector<long long>{0});
    CHECK(window_starts(128, 128, 64) == std::vector<long long>{0});
    CHECK(window_starts(200, 128, 64) == std::vector<long long>{0, 64, 72});
    CHECK(window_starts(256, 128, 64) == std::vector<long long>{0, 64, 128});
    CHECK(window_weight(10, 128, 0, 3) == 1.0);
    CHECK(window_weight(120, 128, 2, 3) == 1.0);
    CHECK(window_weight(-1, 128, 1, 3) == 0.0);
    CHECK(window_weight(64, 128, 1, 3) > 0.99);
}

TEST_CASE("reconstruct a validation clip of the shipped model: BVH, seams, frame rates") {
    const std::string clip_path = std::string(NEMF_SHARED_DIR) + "/data/mocap/cmu_mb/05_01.bvh";
    if (!file_exists(clip_path)) {
        MESSAGE("skipped: " << clip_path << " is absent");
        return;
    }
    nemf_test::aligned_buffer bytes;
    REQUIRE(nemf_test::read_file(std::string(NEMF_SOURCE_DIR) + "/models/default.nemf", bytes));
    nemf::model m;
    const nemf::result r = nemf::model::create(bytes.data(), bytes.size(), m);
    REQUIRE_MESSAGE(r.ok(), r.message);

    bvh_clip clip;
    const bvh_result br = read_bvh_file(clip_path, clip);
    REQUIRE_MESSAGE(br.ok, br.message);
    prepared_clip prep;
    const prep_result pr = prepare_cmu(clip, prep, double(m.arch().fps));
    REQUIRE_MESSAGE(pr.ok, pr.message);
    const double duration = duration_seconds(clip, true);
    const std::size_t J = m.arch().num_joints;

    // 30 fps (the model's): metrics, seams.
    reconstruct_options opt;
    reconstruction rec30;
    prep_result rr = reconstruct(m, prep, duration, opt, rec30);
    REQUIRE_MESSAGE(rr.ok, rr.message);
    CHECK(rec30.frames == prep.features.frames);
    CHECK(rec30.window_starts.size() >= 2);
    recon_metrics met;
    rr = reconstruction_metrics(prep, rec30, met);
    REQUIRE_MESSAGE(rr.ok, rr.message);
    MESSAGE("05_01: " << prep.features.frames << " frames at 30 fps, " << rec30.window_starts.size()
                      << " windows; MPE " << met.mpe_cm << " cm, MRE " << met.mre_deg << " deg, MOE " << met.moe_deg
                      << " deg, MTE " << met.mte_cm << " cm, FDE " << met.fde_cm << " cm, foot skating "
                      << met.foot_skating_cm << " cm (input " << met.foot_skating_input_cm << " cm)");
    CHECK(met.mpe_cm < 15.0);
    CHECK(met.mre_deg < 30.0);
    {  // Per-joint errors: one per joint, the root's rotation error 0 (factored out), means = the overall numbers.
        REQUIRE(met.mpe_per_joint_cm.size() == prep.poses.joints());
        REQUIRE(met.mre_per_joint_deg.size() == prep.poses.joints());
        double sp = 0.0, sr = 0.0;
        for (std::size_t j = 0; j < met.mpe_per_joint_cm.size(); ++j) {
            sp += met.mpe_per_joint_cm[j];
            sr += met.mre_per_joint_deg[j];
        }
        const double nj = static_cast<double>(met.mpe_per_joint_cm.size());
        CHECK(met.mre_per_joint_deg[0] == 0.0);
        CHECK(sp / nj == doctest::Approx(met.mpe_cm).epsilon(1e-9));
        CHECK(sr / (nj - 1.0) == doctest::Approx(met.mre_deg).epsilon(1e-9));
    }
    {  // The trajectory convention: the input's own root velocity through the same integration gives its path back.
        reconstruction own = ground_truth_like(rec30, prep);
        const auto* rv = prep.features.find("root_vel");
        const auto* h = prep.features.find("height");
        std::vector<float> v(own.frames * 3), hh(own.frames), traj(own.frames * 3);
        for (std::size_t i = 0; i < own.frames; ++i) {
            for (int k = 0; k < 3; ++k) v[i * 3 + k] = float(rv->data[i * 3 + k]);
            hh[i] = float(h->data[i * J]);  // joint 0's height = the root's
        }
        const float o[3] = {float(own.trans[0]), float(own.trans[1]), float(own.trans[2])};
        REQUIRE(nemf::integrate_root_trajectory(v.data(), hh.data(), std::uint32_t(own.frames), 1, 1.0f / 30.0f, o,
                                                traj.data()) == nemf::status::ok);
        double e = 0;
        for (std::size_t i = 0; i < own.frames; ++i) {
            double d2 = 0;
            for (int k = 0; k < 3; ++k) d2 += (traj[i * 3 + k] - own.trans[i * 3 + k]) * (traj[i * 3 + k] - own.trans[i * 3 + k]);
            e += std::sqrt(d2);
        }
        MESSAGE("the input's own root velocity integrated the same way: MTE " << 100.0 * e / double(own.frames)
                                                                             << " cm (the decoder's: " << met.mte_cm << " cm)");
        CHECK(100.0 * e / double(own.frames) < 2.0);
    }

    // The BVH: same hierarchy, frame count from the duration, parses back.
    std::vector<std::string> names(prep.poses.skel.names);
    for (double fps : {30.0, 60.0}) {
        reconstruction rec;
        reconstruct_options o;
        o.fps = fps;
        rr = reconstruct(m, prep, duration, o, rec);
        REQUIRE_MESSAGE(rr.ok, rr.message);
        bvh_clip outb;
        rr = reconstruction_to_bvh(clip, names, rec, cmu_unit_to_metres, outb);
        REQUIRE_MESSAGE(rr.ok, rr.message);
        std::string text;
        const bvh_result wr = write_bvh(outb, text);
        REQUIRE_MESSAGE(wr.ok, wr.message);
        bvh_clip back;
        const bvh_result pb = parse_bvh(text, back);
        REQUIRE_MESSAGE(pb.ok, pb.message);
        const std::size_t expect = static_cast<std::size_t>(std::floor(duration * fps + 1e-9)) + 1;
        MESSAGE(fps << " fps: " << back.num_frames << " frames (duration " << duration << " s -> " << expect << ")");
        CHECK(back.num_frames == expect);
        CHECK(std::fabs(back.frame_time - 1.0 / fps) < 1e-8);
        REQUIRE(back.joints.size() == clip.joints.size());
        for (std::size_t j = 0; j < clip.joints.size(); ++j) {
            CHECK(back.joints[j].name == clip.joints[j].name);
            CHECK(back.joints[j].parent == clip.joints[j].parent);
            CHECK(back.joints[j].channels == clip.joints[j].channels);
            for (int k = 0; k < 3; ++k) CHECK(back.joints[j].offset[k] == clip.joints[j].offset[k]);
        }
        // Re-preparing the written BVH (its frame 0 is a real pose, which --first-frame auto keeps, so frame
        // f of the reconstruction is frame f of the re-prepared clip) gives the reconstruction's local
        // rotations, root orientation and root path back: Euler order, folding of the helper joints and units agree.
        if (fps == 30.0) {
            prepared_clip p2;
            const prep_result r2 = prepare_cmu(back, p2, 30.0);
            REQUIRE_MESSAGE(r2.ok, r2.message);
            CHECK(!p2.dropped_first_frame);
            CHECK(p2.features.frames == rec.frames);
            const auto* rot2 = p2.features.find("rotmat");
            const auto* tr2 = p2.features.find("trans");
            double dr = 0, dt = 0;
            for (std::size_t f = 0; f < rec.frames && f < p2.features.frames; ++f) {
                for (std::size_t k = 9; k < J * 9; ++k)
                    dr = std::fmax(dr, std::fabs(rot2->data[f * J * 9 + k] - rec.local_rot[f * J * 9 + k]));
                for (int k = 0; k < 9; ++k) dr = std::fmax(dr, std::fabs(p2.poses.rot(f, 0)[k] - rec.root_rot[f * 9 + k]));
                for (int k = 0; k < 3; ++k) dt = std::fmax(dt, std::fabs(tr2->data[f * 3 + k] - rec.trans[f * 3 + k]));
            }
            MESSAGE("BVH written and re-prepared vs the reconstruction: max rotation matrix difference " << dr
                                                                                                     << ", root path " << dt << " m");
            CHECK(dr < 1e-6);  // 9 significant digits in the file
            CHECK(dt < 1e-5);
        }
    }

    // Frame-rate independence.
    double speeds[3];
    const double rates[3] = {30.0, 60.0, 120.0};
    for (int k = 0; k < 3; ++k) {
        reconstruction rec;
        reconstruct_options o;
        o.fps = rates[k];
        REQUIRE(reconstruct(m, prep, duration, o, rec).ok);
        std::vector<double> w;
        rec.world_positions(w);
        speeds[k] = mean_joint_speed(w, rec.frames, J, rec.fps);
    }
    MESSAGE("mean joint speed at 30 / 60 / 120 fps: " << speeds[0] << " / " << speeds[1] << " / " << speeds[2] << " m/s");
    for (int k = 1; k < 3; ++k) CHECK(std::fabs(speeds[k] / speeds[0] - 1.0) < 0.05);
}

TEST_CASE("a clip shorter than one window is padded") {
    nemf_test::aligned_buffer bytes;
    nemf::model m;
    bvh_clip clip;
    prepared_clip prep;
    if (!load_model_and_clip("02_01", bytes, m, clip, prep)) return;
    reconstruction rec;
    reconstruct_options o;
    o.fps = 60.0;
    const prep_result rr = reconstruct(m, prep, duration_seconds(clip, true), o, rec);
    REQUIRE_MESSAGE(rr.ok, rr.message);
    MESSAGE("02_01: " << prep.features.frames << " frames at 30 fps, padded by " << rec.padded_frames << ", "
                      << rec.frames << " frames at 60 fps");
    if (prep.features.frames < 128) CHECK(rec.padded_frames == 128 - prep.features.frames);
    CHECK(rec.window_starts.size() == 1);
}

TEST_CASE("seams: joint speed near window boundaries against the whole clip (05_01 and 01_01)") {
    nemf_test::aligned_buffer bytes;
    if (!file_exists(std::string(NEMF_SHARED_DIR) + "/data/mocap/cmu_mb/01_01.bvh")) {
        MESSAGE("skipped: the CMU clips are absent");
        return;
    }
    REQUIRE(nemf_test::read_file(std::string(NEMF_SOURCE_DIR) + "/models/default.nemf", bytes));
    nemf::model m;
    REQUIRE(nemf::model::create(bytes.data(), bytes.size(), m).ok());
    for (const std::string name : {"05_01", "01_01"}) {
        bvh_clip clip;
        REQUIRE(read_bvh_file(std::string(NEMF_SHARED_DIR) + "/data/mocap/cmu_mb/" + name + ".bvh", clip).ok);
        prepared_clip prep;
        REQUIRE(prepare_cmu(clip, prep, 30.0).ok);
        const double duration = duration_seconds(clip, true);
        for (double fps : {30.0, 60.0}) {
            reconstruction rec, cut;
            reconstruct_options o;
            o.fps = fps;
            REQUIRE(reconstruct(m, prep, duration, o, rec).ok);
            o.blend = false;
            const prep_result rcut = reconstruct(m, prep, duration, o, cut);
            REQUIRE_MESSAGE(rcut.ok, rcut.message);
            double nb, ab, nc, ac;
            const double rb = seam_ratio(rec, nb, ab), rc = seam_ratio(cut, nc, ac);
            std::string extra;
            if (fps == 30.0) {
                double ng, ag;
                const double rg = seam_ratio(ground_truth_like(rec, prep), ng, ag);
                MESSAGE(name << " ground truth at the same frames: near-seam " << ng << " m/s, mean " << ag << " m/s, ratio " << rg);
            }
            MESSAGE(name << " at " << fps << " fps, " << rec.window_starts.size() << " windows: blended near-seam mean joint speed "
                         << nb << " m/s, clip mean " << ab << " m/s, ratio " << rb << " (hard cuts: " << nc << " / " << ac
                         << " = " << rc << ")");
            CHECK(rb < 1.5);
            const double ab_acc = seam_accel_ratio(rec), ac_acc = seam_accel_ratio(cut);
            MESSAGE(name << " at " << fps << " fps: mean joint acceleration at the overlap middles / clip mean: blended "
                         << ab_acc << ", hard cuts " << ac_acc);
            CHECK(ab_acc < 1.5);
        }
    }
}

TEST_CASE("window_features: the 9-channel global input is the root velocity in the heading frame") {
    // One joint, one frame per case: root orientation R = Ry(yaw) Rx(pitch), root velocity R_y(yaw) (a, b, c);
    // the heading-frame velocity must be (a, b, c) whatever the yaw (the forward axis R e_z projects on
    // the ground at the yaw angle while cos(pitch) > 0). nemf_tools.train's heading_velocity is
    // tested with the same cases in tests/tools/python/test_train.py.
    const double a = 0.7, b = -0.2, c = 1.3;
    for (double yaw : {0.0, 0.5, -1.2, 2.9, -3.1}) {
        for (double pitch : {0.0, 0.3, -1.0}) {
            const double cy = std::cos(yaw), sy = std::sin(yaw), cp = std::cos(pitch), sp = std::sin(pitch);
            // Ry = [[cy,0,sy],[0,1,0],[-sy,0,cy]], Rx = [[1,0,0],[0,cp,-sp],[0,sp,cp]]
            const double R[9] = {cy, sy * sp, sy * cp, 0, cp, -sp, -sy, cy * sp, cy * cp};
            motion_features f;
            f.frames = 1;
            f.fps = 30.0;
            auto add = [&](const char* name, std::vector<std::size_t> shape, std::vector<double> data) {
                feature_array x;
                x.name = name;
                x.shape = std::move(shape);
                x.data = std::move(data);
                f.arrays.push_back(std::move(x));
            };
            add("pos", {1, 3}, {0, 0, 0});
            add("velocity", {1, 3}, {0, 0, 0});
            add("global_xform", {1, 6}, {1, 0, 0, 0, 1, 0});
            add("angular", {1, 3}, {0, 0, 0});
            add("root_orient", {6}, {R[0], R[1], R[2], R[3], R[4], R[5]});
            add("root_vel", {3}, {cy * a + sy * c, b, -sy * a + cy * c});
            std::vector<float> local, global;
            REQUIRE(window_features(f, 0, 2, 1, local, global, 9).ok);
            REQUIRE(global.size() == 18);
            CHECK(global[6] == doctest::Approx(a).epsilon(1e-6));
            CHECK(global[7] == doctest::Approx(b).epsilon(1e-6));
            CHECK(global[8] == doctest::Approx(c).epsilon(1e-6));
            for (int k = 0; k < 9; ++k) CHECK(global[9 + k] == global[k]);  // frame 1 repeats the clip's last
            std::vector<float> g6;
            REQUIRE(window_features(f, 0, 1, 1, local, g6, 6).ok);
            REQUIRE(g6.size() == 6);
            for (int k = 0; k < 6; ++k) CHECK(g6[k] == float(R[k]));
        }
    }
    // Forward axis vertical (Rx(90°)): yaw 0, the velocity passes unchanged; 7 channels are refused.
    motion_features f;
    f.frames = 1;
    const double s = 1.0, z = 0.0;
    for (const char* n : {"pos", "velocity", "angular"}) f.arrays.push_back({n, {1, 3}, {0, 0, 0}});
    f.arrays.push_back({"global_xform", {1, 6}, {1, 0, 0, 0, 1, 0}});
    f.arrays.push_back({"root_orient", {6}, {1, 0, 0, z, z, -s}});
    f.arrays.push_back({"root_vel", {3}, {a, b, c}});
    std::vector<float> local, global;
    REQUIRE(window_features(f, 0, 1, 1, local, global, 9).ok);
    CHECK(global[6] == doctest::Approx(a));
    CHECK(global[7] == doctest::Approx(b));
    CHECK(global[8] == doctest::Approx(c));
    CHECK_FALSE(window_features(f, 0, 1, 1, local, global, 7).ok);
}

TEST_CASE("blend_motions mixes the hidden frames only (the in-betweening evaluation's --slerp-blend)") {
    // Two joints, five frames; frames 0 and 4 observed. `motion` has identity rotations, `other` 60 degrees
    // about z everywhere (joint 1 and the root), translations 0 and (2, 4, 6).
    const std::uint32_t F = 5, J = 2;
    const double a = 60.0 * 3.14159265358979323846 / 180.0;
    const float rz[9] = {float(std::cos(a)), float(-std::sin(a)), 0, float(std::sin(a)), float(std::cos(a)), 0, 0, 0, 1};
    const float eye[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    std::vector<float> ml(F * J * 9), mr(F * 9), mt(F * 3, 0.0f), mp(F * J * 3), ol(F * J * 9), orr(F * 9), ot(F * 3);
    for (std::uint32_t f = 0; f < F; ++f) {
        for (std::uint32_t j = 0; j < J; ++j)
            for (int k = 0; k < 9; ++k) {
                ml[(f * J + j) * 9 + k] = eye[k];
                ol[(f * J + j) * 9 + k] = j == 0 ? eye[k] : rz[k];
            }
        for (int k = 0; k < 9; ++k) mr[f * 9 + k] = eye[k], orr[f * 9 + k] = rz[k];
        for (int k = 0; k < 3; ++k) ot[f * 3 + k] = float(2 * (k + 1));
    }
    const std::int32_t parents[2] = {-1, 0};
    const float offsets[6] = {0, 0, 0, 1, 0, 0};
    const std::uint8_t observed[5] = {1, 0, 0, 0, 1};
    nemf::motion_view other{F, J, ol.data(), orr.data(), ot.data(), nullptr};
    nemf::motion_span motion{F, J, ml.data(), mr.data(), mt.data(), mp.data()};
    REQUIRE(nemf::motion::blend_motions(other, observed, 0.5f, motion, parents, offsets).ok());
    const double c = std::cos(a / 2), s = std::sin(a / 2);
    for (std::uint32_t f = 0; f < F; ++f) {
        const bool hidden = !observed[f];
        const float* r1 = &ml[(f * J + 1) * 9];
        CHECK(r1[0] == doctest::Approx(hidden ? c : 1.0).epsilon(1e-6));
        CHECK(r1[3] == doctest::Approx(hidden ? s : 0.0).epsilon(1e-6));
        CHECK(mr[f * 9 + 3] == doctest::Approx(hidden ? s : 0.0).epsilon(1e-6));
        CHECK(mt[f * 3 + 2] == doctest::Approx(hidden ? 3.0 : 0.0));
        if (hidden) {  // joint 1 at its offset rotated by the root-frame rotation of joint 0 (identity)
            CHECK(mp[(f * J + 1) * 3 + 0] == doctest::Approx(1.0));
            CHECK(mp[(f * J + 1) * 3 + 1] == doctest::Approx(0.0));
        }
    }
    CHECK_FALSE(nemf::motion::blend_motions(other, observed, 1.5f, motion, parents, offsets).ok());
    CHECK_FALSE(nemf::motion::blend_motions(other, observed, std::nanf(""), motion, parents, offsets).ok());
}

TEST_CASE("mirror_average: mirroring the input mirrors the output (06_11)") {
    nemf_test::aligned_buffer bytes;
    nemf::model m;
    bvh_clip clip;
    prepared_clip x, xm;
    if (!load_model_and_clip("06_11", bytes, m, clip, x)) return;
    REQUIRE(mirror_prepared(x, xm).ok);
    // The mirror of the mirror is the clip itself, bit for bit.
    pose_sequence back;
    REQUIRE(mirror_poses(xm.poses, back).ok);
    CHECK(back.rotations == x.poses.rotations);
    CHECK(back.translations == x.poses.translations);
    std::vector<std::size_t> partner;
    REQUIRE(mirror_partners(x.poses.skel, cmu_mirror_pairs(), partner).ok);
    CHECK(partner[static_cast<std::size_t>(x.poses.skel.find("LeftHand"))] == static_cast<std::size_t>(x.poses.skel.find("RightHand")));
    // A pairing that breaks the hierarchy is refused.
    CHECK_FALSE(mirror_partners(x.poses.skel, {{"LeftHand", "RightFoot"}}, partner).ok);
    CHECK_FALSE(mirror_partners(x.poses.skel, {{"LeftHand", "NoSuchJoint"}}, partner).ok);
    REQUIRE(mirror_partners(x.poses.skel, cmu_mirror_pairs(), partner).ok);

    reconstruct_options o;
    o.mirror_average = true;
    const double dur = duration_seconds(clip, true);
    reconstruction ra, rb, plain;
    prep_result r = reconstruct(m, x, dur, o, ra);
    REQUIRE_MESSAGE(r.ok, r.message);
    r = reconstruct(m, xm, dur, o, rb);
    REQUIRE_MESSAGE(r.ok, r.message);
    r = reconstruct(m, x, dur, reconstruct_options(), plain);
    REQUIRE_MESSAGE(r.ok, r.message);
    REQUIRE(ra.frames == rb.frames);
    REQUIRE(ra.window_starts.size() > 1);
    CHECK(ra.frames_decoded == 2 * plain.frames_decoded);
    const double s[3] = {-1.0, 1.0, 1.0};
    double worst_rot = 0.0, worst_pos = 0.0, worst_trans = 0.0, moved = 0.0;
    const std::uint32_t J = ra.joints;
    for (std::size_t f = 0; f < ra.frames; ++f) {
        for (std::uint32_t j = 0; j < J; ++j) {
            const double* A = &ra.local_rot[(f * J + partner[j]) * 9];
            const double* B = &rb.local_rot[(f * J + j) * 9];
            for (int a = 0; a < 3; ++a)
                for (int b = 0; b < 3; ++b) worst_rot = std::max(worst_rot, std::fabs(B[a * 3 + b] - s[a] * A[a * 3 + b] * s[b]));
            for (int c = 0; c < 3; ++c) {
                worst_pos = std::max(worst_pos, std::fabs(rb.pos[(f * J + j) * 3 + c] - s[c] * ra.pos[(f * J + partner[j]) * 3 + c]));
                moved = std::max(moved, std::fabs(ra.pos[(f * J + j) * 3 + c] - plain.pos[(f * J + j) * 3 + c]));
            }
        }
        for (int a = 0; a < 3; ++a) {
            for (int b = 0; b < 3; ++b)
                worst_rot = std::max(worst_rot, std::fabs(rb.root_rot[f * 9 + a * 3 + b] - s[a] * ra.root_rot[f * 9 + a * 3 + b] * s[b]));
            worst_trans = std::max(worst_trans, std::fabs(rb.trans[f * 3 + a] - s[a] * ra.trans[f * 3 + a]));
        }
    }
    MESSAGE("06_11 mirror_average: input mirrored vs output mirrored, max difference rotations " << worst_rot << ", positions "
                                                                                          << worst_pos << " m, root path "
                                                                                          << worst_trans << " m; "
                                                                                          << moved << " m from the plain decode");
    CHECK(worst_rot < 1e-9);
    CHECK(worst_pos < 1e-9);
    CHECK(worst_trans < 1e-4);
    CHECK(moved > 1e-3);  // the average is not the plain decode
}

TEST_CASE("in-betweening with mirror_average: mirroring the window mirrors the result (07_05, gap 30)") {
    nemf_test::aligned_buffer bytes;
    nemf::model m;
    bvh_clip clip;
    prepared_clip prep;
    if (!load_model_and_clip("07_05", bytes, m, clip, prep)) return;
    motion_window w, wm, back;
    REQUIRE(cut_window(prep, 0, 128, w).ok);
    REQUIRE(mirror_window(w, prep.poses.skel, wm).ok);
    REQUIRE(mirror_window(wm, prep.poses.skel, back).ok);
    CHECK(back.local_rot == w.local_rot);  // an involution, bit for bit
    CHECK(back.root_rot == w.root_rot);
    CHECK(back.trans == w.trans);
    std::vector<std::uint8_t> observed(128);
    REQUIRE(nemf::gap_mask(128, 30, observed.data()).ok());
    inbetween_settings s;
    s.method = inbetween_method::nemf;
    s.solver.max_iterations = 5;
    s.mirror_average = true;
    inbetween_outcome a, b, plain;
    prep_result r = run_inbetween(m, prep.poses.skel, w, observed, s, a);
    REQUIRE_MESSAGE(r.ok, r.message);
    r = run_inbetween(m, prep.poses.skel, wm, observed, s, b);
    REQUIRE_MESSAGE(r.ok, r.message);
    s.mirror_average = false;
    r = run_inbetween(m, prep.poses.skel, w, observed, s, plain);
    REQUIRE_MESSAGE(r.ok, r.message);
    motion_window bm;
    REQUIRE(mirror_window(b.motion, prep.poses.skel, bm).ok);
    double worst = 0.0, moved = 0.0;
    for (std::size_t k = 0; k < a.motion.local_rot.size(); ++k) {
        worst = std::max(worst, double(std::fabs(bm.local_rot[k] - a.motion.local_rot[k])));
        moved = std::max(moved, double(std::fabs(plain.motion.local_rot[k] - a.motion.local_rot[k])));
    }
    for (std::size_t k = 0; k < a.motion.trans.size(); ++k) worst = std::max(worst, double(std::fabs(bm.trans[k] - a.motion.trans[k])));
    MESSAGE("07_05 gap 30: the mirrored window's in-between mirrored back is " << worst << " from the window's; the average is "
                                                                               << moved << " from the plain in-between");
    CHECK(worst < 1e-4);
    CHECK(moved > 1e-3);
    for (std::size_t f = 0; f < 128; ++f)  // observed frames are the input's
        if (observed[f])
            for (int c = 0; c < 3; ++c) CHECK(a.motion.trans[f * 3 + c] == doctest::Approx(w.trans[f * 3 + c]).epsilon(1e-5));
}

TEST_CASE("in-betweening with time shifts: a hidden run is averaged over the shifted views that hold it and its borders") {
    nemf_test::aligned_buffer bytes;
    nemf::model m;
    bvh_clip clip;
    prepared_clip prep;
    if (!load_model_and_clip("07_05", bytes, m, clip, prep)) return;
    motion_window w;
    REQUIRE(cut_window(prep, 0, 128, w).ok);
    std::vector<std::uint8_t> observed(128);
    REQUIRE(nemf::gap_mask(128, 30, observed.data()).ok());  // hidden 49..78
    inbetween_settings s;
    s.method = inbetween_method::nemf;
    s.solver.max_iterations = 5;
    inbetween_outcome plain, far, two;
    prep_result r = run_inbetween(m, prep.poses.skel, w, observed, s, plain);
    REQUIRE_MESSAGE(r.ok, r.message);
    // Shifts of +-100 frames leave the gap and its borders (48..79) outside both views: nothing is averaged in.
    s.time_shift_views = 3;
    s.time_shift_frames = 100;
    r = run_inbetween(m, prep.poses.skel, w, observed, s, far);
    REQUIRE_MESSAGE(r.ok, r.message);
    CHECK(far.motion.local_rot == plain.motion.local_rot);
    CHECK(far.motion.trans == plain.motion.trans);
    // Two views (0 and +16): the gap is the midpoint of the plain in-between and that of the window moved
    // 16 frames on (its last 16 frames repeat frame 127 and are hidden), moved back.
    s.time_shift_views = 2;
    s.time_shift_frames = 16;
    r = run_inbetween(m, prep.poses.skel, w, observed, s, two);
    REQUIRE_MESSAGE(r.ok, r.message);
    motion_window view = w;
    std::vector<std::uint8_t> vo(128, 0);
    for (std::uint32_t i = 0; i < 128; ++i) {
        const std::uint32_t f = std::min(i + 16, 127u);
        nemf::motion::impl::copy_window_frame(w, f, view, i);
        vo[i] = f == i + 16 ? observed[f] : 0;
    }
    inbetween_settings single = s;
    single.time_shift_views = 1;
    inbetween_outcome shifted;
    r = run_inbetween(m, prep.poses.skel, view, vo, single, shifted);
    REQUIRE_MESSAGE(r.ok, r.message);
    motion_window expected = plain.motion, moved_back = plain.motion;
    for (std::uint32_t f = 16; f < 128; ++f) nemf::motion::impl::copy_window_frame(shifted.motion, f - 16, moved_back, f);
    const fk_skeleton k = fk_skeleton_of(prep.poses.skel);
    nemf::motion_span span = expected.span();
    REQUIRE(blend_motions(moved_back.view(false), observed.data(), 0.5f, span, k.parents.data(), k.offsets.data()).ok());
    double worst = 0.0, moved = 0.0;
    for (std::size_t i = 0; i < expected.local_rot.size(); ++i) {
        worst = std::max(worst, double(std::fabs(two.motion.local_rot[i] - expected.local_rot[i])));
        moved = std::max(moved, double(std::fabs(two.motion.local_rot[i] - plain.motion.local_rot[i])));
    }
    for (std::size_t i = 0; i < expected.trans.size(); ++i)
        worst = std::max(worst, double(std::fabs(two.motion.trans[i] - expected.trans[i])));
    MESSAGE("07_05 gap 30, views 0 and +16: " << worst << " from the midpoint computed here; " << moved << " from the plain in-between");
    CHECK(worst < 1e-6);
    CHECK(moved > 1e-3);
    // Keyframes every 20 with three views (0, +16, -16): runs are averaged over different view sets, yet the
    // observed frames stay the input's and the transitions are no faster than the input's fastest step.
    REQUIRE(nemf::keyframe_mask(128, 20, observed.data()).ok());
    s.time_shift_views = 3;
    s.lock_feet = true;
    inbetween_outcome keys;
    r = run_inbetween(m, prep.poses.skel, w, observed, s, keys);
    REQUIRE_MESSAGE(r.ok, r.message);
    std::vector<double> wi, wo;
    nemf::motion::impl::world_positions(w, wi);
    nemf::motion::impl::world_positions(keys.motion, wo);
    const std::size_t J = w.joints;
    auto step = [J](const std::vector<double>& p, std::size_t f) {
        double mx = 0.0;
        for (std::size_t j = 0; j < J; ++j) {
            double d = 0.0;
            for (std::size_t c = 0; c < 3; ++c) d += std::pow(p[((f + 1) * J + j) * 3 + c] - p[(f * J + j) * 3 + c], 2);
            mx = std::max(mx, std::sqrt(d));
        }
        return mx;
    };
    double input_max = 0.0, transition = 0.0, observed_err = 0.0;
    for (std::size_t f = 0; f + 1 < 128; ++f) {
        input_max = std::max(input_max, step(wi, f));
        if ((observed[f] != 0) != (observed[f + 1] != 0)) transition = std::max(transition, step(wo, f));
    }
    for (std::size_t f = 0; f < 128; ++f)
        if (observed[f])
            for (std::size_t i = 0; i < J * 3; ++i) observed_err = std::max(observed_err, std::fabs(wo[f * J * 3 + i] - wi[f * J * 3 + i]));
    MESSAGE("07_05 every 20, three views: transition step " << transition << " m against the input's largest " << input_max
                                                            << " m; observed frames within " << observed_err << " m");
    CHECK(transition <= input_max);
    CHECK(observed_err < 1e-4);
}
