// nemf tools: the tool side of re-navigating (include/nemf/renavigate.hpp): target paths on the ground
// (a file, a line, a circle, a sine), the two methods (nemf: latent optimisation; reroot: the reference
// with its root moved onto the path), and the report's measures. Tool code: it allocates, never throws,
// does no file I/O.
//
// Conventions as inbetween_tool.hpp: motion windows at the model's fps, y up, metres; a path is frames x 3
// world points whose y is not used (the ground plane is x, z).
#pragma once

#include <chrono>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "nemf/renavigate.hpp"
#include "nemf/soft_dtw.hpp"
#include "motion/inbetween_tool.hpp"
#include "motion/reconstruct.hpp"

namespace nemf {
namespace motion {

// A target path: points given (one per output frame), or a shape laid from the reference's first root
// position along its first heading (the root's body +z, horizontal):
//   line:   `length` metres, uniform speed;
//   circle: radius `radius`, turning right, at the reference's pace (arc length per frame = the
//           reference's horizontal root travel over the window / (frames - 1));
//   sine:   lateral offset amplitude * sin(2 pi u / period) at distance u along the heading, u advancing
//           at the reference's pace.
enum class path_kind { points, line, circle, sine };
struct path_spec {
    path_kind kind = path_kind::line;
    double length = 4.0, radius = 1.5, amplitude = 0.5, period = 2.0;
    std::vector<double> points;  // points: x, z per frame
};

// Horizontal unit heading (root body +z with y removed) and the right vector (up x heading) of a root rotation.
inline bool heading_of(const float* R, double fwd[3], double right[3]) {
    double x = R[2], z = R[8];
    const double n = std::sqrt(x * x + z * z);
    if (!(n > 1e-9)) return false;
    x /= n, z /= n;
    fwd[0] = x, fwd[1] = 0.0, fwd[2] = z;
    right[0] = z, right[1] = 0.0, right[2] = -x;
    return true;
}

inline prep_result make_path(const path_spec& spec, const motion_window& ref, std::uint32_t frames, std::vector<float>& path) {
    if (frames < 2) return prep_fail("a path needs at least 2 frames");
    path.assign(std::size_t{frames} * 3, 0.0f);
    if (spec.kind == path_kind::points) {
        if (spec.points.size() != std::size_t{frames} * 2)
            return prep_fail("the path has " + std::to_string(spec.points.size() / 2) + " points; the output has " +
                             std::to_string(frames) + " frames (one point per frame at the model's fps)");
        double travel = 0.0;
        for (std::uint32_t f = 0; f < frames; ++f) {
            const double x = spec.points[2 * f], z = spec.points[2 * f + 1];
            if (!std::isfinite(x) || !std::isfinite(z)) return prep_fail("path point " + std::to_string(f) + " is not finite");
            path[3 * f] = static_cast<float>(x), path[3 * f + 2] = static_cast<float>(z);
            if (f > 0) travel += std::hypot(x - spec.points[2 * f - 2], z - spec.points[2 * f - 1]);
        }
        if (!(travel > 1e-6)) return prep_fail("the path has zero length (every point is the same)");
        return prep_result();
    }
    if (ref.frames < 2) return prep_fail("the reference needs at least 2 frames");
    double fwd[3], right[3];
    if (!heading_of(ref.root_rot.data(), fwd, right)) return prep_fail("the reference's first frame has no horizontal heading");
    const double sx = ref.trans[0], sz = ref.trans[2];
    double travel = 0.0;
    for (std::uint32_t f = 1; f < ref.frames; ++f)
        travel += std::hypot(double(ref.trans[3 * f]) - ref.trans[3 * f - 3], double(ref.trans[3 * f + 2]) - ref.trans[3 * f - 1]);
    const double pace = travel / double(frames - 1);  // metres per frame
    if ((spec.kind == path_kind::circle || spec.kind == path_kind::sine) && !(pace > 1e-6))
        return prep_fail("the reference does not travel: a circle or a sine needs its pace");
    for (std::uint32_t f = 0; f < frames; ++f) {
        double along = 0.0, side = 0.0;
        switch (spec.kind) {
            case path_kind::line:
                if (!(spec.length > 0.0) || !std::isfinite(spec.length)) return prep_fail("--line needs a positive length in metres");
                along = spec.length * f / double(frames - 1);
                break;
            case path_kind::circle: {
                if (!(spec.radius > 0.0) || !std::isfinite(spec.radius)) return prep_fail("--circle needs a positive radius in metres");
                const double th = pace * f / spec.radius;
                along = spec.radius * std::sin(th);
                side = spec.radius * (1.0 - std::cos(th));
                break;
            }
            case path_kind::sine:
                if (!std::isfinite(spec.amplitude) || !(spec.period > 0.0) || !std::isfinite(spec.period))
                    return prep_fail("--sine needs a finite amplitude and a positive period in metres");
                along = pace * f;
                side = spec.amplitude * std::sin(2.0 * 3.14159265358979323846 * along / spec.period);
                break;
            case path_kind::points: break;
        }
        path[3 * f] = static_cast<float>(sx + along * fwd[0] + side * right[0]);
        path[3 * f + 2] = static_cast<float>(sz + along * fwd[2] + side * right[2]);
    }
    return prep_result();
}

enum class renavigate_method { nemf, reroot };

// nemf's initial latents: the encoders applied to the reference window itself, or to its reroot (the
// reference moved onto the path, heading turned along it: the decoded start then already follows the path).
enum class renavigate_init { reference, reroot };

struct renavigate_settings {
    renavigate_method method = renavigate_method::nemf;
    renavigate_init init = renavigate_init::reroot;
    bool lock_feet = false;  // hold feet in floor contact in place (lock_cmu_feet on every frame), both methods
    renavigate_options options;
};

struct renavigate_outcome {
    motion_window motion;  // the output window (positions: FK over the clip's skeleton)
    std::vector<float> z_l, z_g, energy;
    solver_report report;
    double solve_ms = 0.0, total_ms = 0.0;
};

// Root-relative positions of a window by forward kinematics over the parents and offsets given.
inline void window_positions(motion_window& w, const std::int32_t* parents, const float* offsets) {
    std::vector<float> G(std::size_t{w.joints} * 9);
    for (std::uint32_t f = 0; f < w.frames; ++f)
        fk::forward_kinematics(parents, offsets, w.joints, &w.local_rot[std::size_t{f} * w.joints * 9], G.data(),
                               &w.pos[std::size_t{f} * w.joints * 3]);
}

// The re-navigating features of a window (renavigate_features over its own positions).
inline prep_result window_features(const model& m, const motion_window& w, std::vector<float>& canon, std::vector<float>& cosines) {
    canon.assign(std::size_t{w.frames} * w.joints * 3, 0.0f);
    cosines.assign(w.frames, 0.0f);
    const result r = renavigate_features(m, w.view(), canon.data(), cosines.data());
    if (!r) return prep_fail(std::string("renavigate_features: ") + r.message);
    return prep_result();
}

// reroot: the reference's frames 0 .. frames-1 (its last frame held when the output is longer), its root's
// horizontal position on the path, each frame's root orientation turned about y by the angle from the
// reference's overall direction of travel (first to last root position) to the path's tangent there.
inline prep_result reroot_motion(const motion_window& ref, const std::vector<float>& path, std::uint32_t frames,
                                 const skeleton& skel, motion_window& out) {
    const std::uint32_t J = ref.joints;
    out.resize(frames, J);
    out.fps = ref.fps;
    out.first_frame = ref.first_frame;
    const double dx = double(ref.trans[3 * (ref.frames - 1)]) - ref.trans[0];
    const double dz = double(ref.trans[3 * (ref.frames - 1) + 2]) - ref.trans[2];
    double base = std::atan2(dx, dz);  // yaw of a direction (x, z): about y, from +z towards +x
    if (!(std::hypot(dx, dz) > 1e-6)) {
        double fwd[3], right[3];
        if (!heading_of(ref.root_rot.data(), fwd, right)) return prep_fail("the reference has no direction to turn");
        base = std::atan2(fwd[0], fwd[2]);
    }
    for (std::uint32_t f = 0; f < frames; ++f) {
        const std::uint32_t s = f < ref.frames ? f : ref.frames - 1;
        const std::uint32_t a = f > 0 ? f - 1 : f, b = f + 1 < frames ? f + 1 : f;
        const double tx = double(path[3 * b]) - path[3 * a], tz = double(path[3 * b + 2]) - path[3 * a + 2];
        const double yaw = (std::hypot(tx, tz) > 1e-9 ? std::atan2(tx, tz) : base) - base;
        const float c = static_cast<float>(std::cos(yaw)), sn = static_cast<float>(std::sin(yaw));
        const float Y[9] = {c, 0.0f, sn, 0.0f, 1.0f, 0.0f, -sn, 0.0f, c};  // rotation about y by yaw
        rot::multiply(Y, &ref.root_rot[std::size_t{s} * 9], &out.root_rot[std::size_t{f} * 9]);
        for (std::size_t k = 0; k < std::size_t{J} * 9; ++k) out.local_rot[std::size_t{f} * J * 9 + k] = ref.local_rot[std::size_t{s} * J * 9 + k];
        out.trans[3 * f] = path[3 * f];
        out.trans[3 * f + 1] = ref.trans[3 * s + 1];
        out.trans[3 * f + 2] = path[3 * f + 2];
    }
    const fk_skeleton k = fk_skeleton_of(skel);
    window_positions(out, k.parents.data(), k.offsets.data());
    return prep_result();
}

// nemf: z_l and z_g from the encoders (z = mu) of the reference window or of its reroot (settings.init), then renavigate (Adam on the
// energy of renavigate.hpp) against the reference's features, then decode_window from the path's first
// point. The reference's features use forward kinematics over the model's skeleton, as the decoded ones.
inline prep_result run_renavigate(const model& m, const skeleton& skel, const motion_window& ref, const std::vector<float>& path,
                                  std::uint32_t frames, const renavigate_settings& settings, renavigate_outcome& out) {
    out = renavigate_outcome();
    const auto t0 = std::chrono::steady_clock::now();
    const std::vector<std::uint8_t> none_observed(frames, 0);
    if (settings.method == renavigate_method::reroot) {
        prep_result pr = reroot_motion(ref, path, frames, skel, out.motion);
        if (pr && settings.lock_feet) pr = lock_cmu_feet(skel, none_observed, out.motion);
        out.total_ms = impl::ms_since(t0);
        return pr;
    }
    const architecture& a = m.arch();
    if (!m.has_skeleton() || m.skeleton().num_joints != ref.joints)
        return prep_fail("the model's skeleton does not have the reference's " + std::to_string(ref.joints) + " joints");
    if (frames > a.clip_length || ref.frames > a.clip_length) return prep_fail("the window is longer than the model's clip length");
    motion_window model_ref = ref;
    const skeleton_view& ms = m.skeleton();
    window_positions(model_ref, ms.parents, ms.offsets);
    std::vector<float> canon, cosines;
    prep_result pr = window_features(m, model_ref, canon, cosines);
    if (!pr) return pr;
    motion_features f;
    motion_window start;
    if (settings.init == renavigate_init::reroot) {
        pr = reroot_motion(ref, path, frames, skel, start);
        if (!pr) return pr;
    }
    pr = features_of_window(skel, settings.init == renavigate_init::reroot ? start : ref, f);
    if (pr) pr = encode_window(m, f, 0, out.z_l, out.z_g);
    if (!pr) return pr;
    renavigate_options opt = settings.options;
    out.energy.assign(std::size_t{opt.max_iterations} + 1, 0.0f);
    opt.energy_log = out.energy.data();
    opt.energy_log_capacity = static_cast<std::uint32_t>(out.energy.size());
    const renavigate_reference rr{ref.frames, canon.data(), cosines.data()};
    aligned_bytes ws;
    ws.resize(renavigate_workspace_size_bytes(m, frames, ref.frames));
    if (ws.size == 0) return prep_fail("the model cannot re-navigate this window (renavigate_workspace_size_bytes is 0)");
    const auto ts = std::chrono::steady_clock::now();
    result r = renavigate(m, path.data(), frames, rr, opt, out.z_l.data(), out.z_g.data(), ws.data, ws.size, out.report);
    out.solve_ms = impl::ms_since(ts);
    if (!r) return prep_fail(std::string("renavigate: ") + r.message);
    out.energy.resize(std::min<std::size_t>(out.energy.size(), std::size_t{out.report.iterations} + 1));
    out.motion.resize(frames, ref.joints);
    out.motion.fps = ref.fps;
    out.motion.first_frame = ref.first_frame;
    aligned_bytes dw;
    dw.resize(decode_window_size_bytes(m, frames));
    motion_span span = out.motion.span();
    r = decode_window(m, out.z_l.data(), out.z_g.data(), 0, path.data(), dw.data, dw.size, span);
    if (!r) return prep_fail(std::string("decode_window: ") + r.message);
    const fk_skeleton k = fk_skeleton_of(skel);
    window_positions(out.motion, k.parents.data(), k.offsets.data());
    if (settings.lock_feet) {
        pr = lock_cmu_feet(skel, none_observed, out.motion);
        if (!pr) return pr;
    }
    out.total_ms = impl::ms_since(t0);
    return prep_result();
}

// The report's measures of an output window against its path and the reference window.
struct renavigate_measures {
    double trajectory_error_cm = 0.0;     // mean over frames of the horizontal root-to-path distance
    double style_distance = 0.0;          // D (gamma 0.1) of canonical joint positions, output vs reference
    double foot_skating_cm = 0.0;         // the authors' src/evaluation.py, all frames
    double foot_skating_reference_cm = 0.0;
};

inline prep_result renavigate_measures_of(const model& m, const skeleton& skel, const motion_window& out, const motion_window& ref,
                                          const std::vector<float>& path, double floor_height, renavigate_measures& res) {
    res = renavigate_measures();
    double sum = 0.0;
    for (std::uint32_t f = 0; f < out.frames; ++f)
        sum += std::hypot(double(out.trans[3 * f]) - path[3 * f], double(out.trans[3 * f + 2]) - path[3 * f + 2]);
    res.trajectory_error_cm = 100.0 * sum / out.frames;
    std::vector<float> co, cr, xo, xr;
    prep_result pr = window_features(m, out, co, xo);
    if (pr) pr = window_features(m, ref, cr, xr);
    if (!pr) return pr;
    std::vector<float> ws(soft_dtw_divergence_workspace_count(out.frames, ref.frames));
    float d = 0.0f;
    const result r = soft_dtw_divergence(co.data(), out.frames, cr.data(), ref.frames, 3 * out.joints, 0.1f, ws.data(), ws.size(), &d);
    if (!r) return prep_fail(std::string("style distance: ") + r.message);
    res.style_distance = d;
    std::vector<int> feet;
    const prep_result fr = skating_feet(skel, feet);
    if (!fr) return fr;
    std::vector<double> wo, wr;
    impl::world_positions(out, wo);
    impl::world_positions(ref, wr);
    std::size_t used = 0;
    res.foot_skating_cm = foot_skating_on(wo, out.frames, out.joints, feet, floor_height, out.fps,
                                          std::vector<std::uint8_t>(out.frames, 1), used);
    res.foot_skating_reference_cm = foot_skating_on(wr, ref.frames, ref.joints, feet, floor_height, ref.fps,
                                                    std::vector<std::uint8_t>(ref.frames, 1), used);
    return prep_result();
}

}  // namespace motion
}  // namespace nemf
