// nemf: implementation of motion.hpp. Not a public header.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "nemf/encoder.hpp"
#include "nemf/field.hpp"
#include "nemf/memory.hpp"
#include "nemf/rotations.hpp"
#include "nemf/skeleton.hpp"
#include "nemf/detail/message_writer.hpp"

namespace nemf {
namespace detail {

// One clip frame's FK on the model's skeleton with joint 0's rotation the identity: local rotations L,
// global rotations G (row-major 9 per joint), root-relative positions P (3 per joint), and the root's
// world orientation R (row-major 9).
struct front_frame {
    float* L;
    float* G;
    float* P;
    float R[9];
};

inline std::size_t front_frame_floats(std::uint32_t J) noexcept { return std::size_t{J} * (9 + 9 + 3); }

inline void quat_matrix(const glm::quat& q, float* m) noexcept {
    const float n = std::sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
    const float wxyz[4] = {q.w / n, q.x / n, q.y / n, q.z / n};
    rot::matrix_from_quat(wxyz, m);
}

inline void front_fk(const std::int32_t* parents, const float* offsets, std::uint32_t J, const glm::quat* q,
                     front_frame& f) noexcept {
    quat_matrix(q[0], f.R);
    rot::set_identity(f.L);
    rot::set_identity(f.G);
    f.P[0] = f.P[1] = f.P[2] = 0.0f;
    for (std::uint32_t j = 1; j < J; ++j) {
        quat_matrix(q[j], f.L + 9 * j);
        const std::size_t p = static_cast<std::size_t>(parents[j]);
        fk::fk_step(f.G + 9 * p, f.P + 3 * p, f.L + 9 * j, offsets + 3 * j, f.G + 9 * j, f.P + 3 * j);
    }
}

// The model checks every motion.hpp call shares.
inline bool front_model(const model& m, result& r) noexcept {
    if (!m.valid()) return fail(r, status::invalid_model).text("the model was never created successfully"), false;
    if (!m.has_skeleton()) return fail(r, status::bad_argument).text("the model has no skeleton (SKEL)"), false;
    const encoder_program& lp = m.encoder(encoder_id::local);
    const encoder_program& gp = m.encoder(encoder_id::global);
    if (!lp.present || !gp.present)
        return fail(r, status::bad_argument).text("the model has no local and global encoders (LENC, GENC)"), false;
    const std::uint32_t J = m.arch().num_joints;
    if (m.skeleton().num_joints != J)
        return fail(r, status::bad_argument).text("the skeleton does not have the model's joints"), false;
    if (lp.input_channels != 15 * J || (gp.input_channels != 6 && gp.input_channels != 9) ||
        gp.input_frames != lp.input_frames || lp.input_frames == 0)
        return fail(r, status::bad_argument)
                   .text("the encoders' inputs are not 15 x joints (local) and 6 or 9 (global) channels over the same frames"),
               false;
    if (gp.input_channels == 9 && m.skeleton().up_axis != 1)
        return fail(r, status::bad_argument).text("the 9-channel global encoder input needs a y-up skeleton"), false;
    if (!(m.arch().fps > 0.0f)) return fail(r, status::bad_argument).text("the model's fps is not positive"), false;
    return true;
}

inline bool front_poses(const model& m, const pose_view& p, std::uint32_t lo, std::uint32_t hi, result& r) noexcept {
    const std::uint32_t J = m.arch().num_joints;
    if (p.local_rotations == nullptr || p.root_translations == nullptr)
        return fail(r, status::null_argument).text("pose_view lacks local_rotations or root_translations"), false;
    if (p.frames == 0) return fail(r, status::bad_argument).text("pose_view has no frames"), false;
    if (p.joints != J)
        return fail(r, status::bad_argument).text("pose_view has ").num(p.joints).text(" joints, the model ").num(J), false;
    if (p.offsets != nullptr)
        for (std::size_t k = 0; k < std::size_t{J} * 3; ++k)
            if (!std::isfinite(p.offsets[k]))
                return fail(r, status::non_finite_input).text("pose_view offsets of joint ").num(k / 3).text(" are not finite"),
                       false;
    for (std::uint32_t f = lo; f <= hi; ++f) {
        const glm::vec3& t = p.root_translations[f];
        if (!std::isfinite(t.x) || !std::isfinite(t.y) || !std::isfinite(t.z))
            return fail(r, status::non_finite_input).text("root translation of frame ").num(f).text(" is not finite"), false;
        for (std::uint32_t j = 0; j < J; ++j) {
            const glm::quat& q = p.local_rotations[std::size_t{f} * J + j];
            if (!std::isfinite(q.w) || !std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(q.z))
                return fail(r, status::non_finite_input).text("rotation of frame ").num(f).text(" joint ").num(j).text(" is not finite"),
                       false;
            if (!(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z >= 1e-6f))
                return fail(r, status::bad_argument).text("rotation of frame ").num(f).text(" joint ").num(j).text(" has length below 1e-3"),
                       false;
        }
    }
    return true;
}

}  // namespace detail

inline std::size_t encoder_input_floats(const model& m, encoder_id id) noexcept {
    if (!m.valid() || !m.encoder(id).present) return 0;
    const encoder_program& p = m.encoder(id);
    return std::size_t{p.input_frames} * p.input_channels;
}

inline std::size_t encoder_features_workspace_size_bytes(const model& m) noexcept {
    if (!m.valid()) return 0;
    return 3 * round_floats(detail::front_frame_floats(m.arch().num_joints)) * sizeof(float) + cache_line_bytes;
}

inline result encoder_features(const model& m, const pose_view& poses, std::uint32_t start, float* local,
                               std::size_t local_count, float* global, std::size_t global_count, void* workspace,
                               std::size_t workspace_bytes, std::uint32_t window_frames) noexcept {
    result r;
    if (!detail::front_model(m, r)) return r;
    if (local == nullptr || global == nullptr || workspace == nullptr)
        return detail::fail(r, status::null_argument).text("null local, global or workspace"), r;
    const encoder_program& lp = m.encoder(encoder_id::local);
    const encoder_program& gp = m.encoder(encoder_id::global);
    const std::uint32_t J = m.arch().num_joints, W = lp.input_frames, C = gp.input_channels;
    if (local_count != encoder_input_floats(m, encoder_id::local) || global_count != encoder_input_floats(m, encoder_id::global))
        return detail::fail(r, status::bad_argument)
                   .text("local / global hold ").num(local_count).text(" / ").num(global_count).text(" floats, the encoders take ")
                   .num(encoder_input_floats(m, encoder_id::local)).text(" / ").num(encoder_input_floats(m, encoder_id::global)),
               r;
    if (workspace_bytes < encoder_features_workspace_size_bytes(m))
        return detail::fail(r, status::buffer_too_small).text("workspace below encoder_features_workspace_size_bytes"), r;
    if (poses.frames != 0 && start >= poses.frames)
        return detail::fail(r, status::bad_argument).text("window start ").num(start).text(" is not below the clip's ").num(poses.frames).text(" frames"),
               r;
    const std::uint32_t T = poses.frames;
    if (window_frames > 0 && std::uint64_t{start} + window_frames > T)
        return detail::fail(r, status::bad_argument).text("window frames ").num(window_frames).text(" from ").num(start)
                   .text(" run past the clip's ").num(T).text(" frames"),
               r;
    const std::uint32_t last = T == 0 ? 0 : T - 1;  // the clip's last frame
    const std::uint32_t read_last = window_frames > 0 ? start + window_frames - 1 : last;  // the window's last read frame
    const std::uint64_t end = std::uint64_t{start} + W;  // one past the window's last unclamped frame
    const std::uint32_t top = end - 1 > read_last ? read_last : static_cast<std::uint32_t>(end - 1);
    const std::uint32_t lo = start == 0 ? 0 : start - 1, hi = top + 1 > last ? last : top + 1;
    if (!detail::front_poses(m, poses, lo, hi, r)) return r;

    const std::int32_t* parents = m.skeleton().parents;
    const float* offsets = poses.offsets != nullptr ? poses.offsets : m.skeleton().offsets;
    float* base = static_cast<float*>(align_up(workspace));
    const std::size_t slot = round_floats(detail::front_frame_floats(J));
    detail::front_frame fr[3];
    for (int k = 0; k < 3; ++k) {
        float* s = base + k * slot;
        fr[k].L = s;
        fr[k].G = s + std::size_t{J} * 9;
        fr[k].P = s + std::size_t{J} * 18;
    }
    const float fps = m.arch().fps;
    for (std::uint32_t t = 0; t < W; ++t) {
        const std::uint32_t c = std::uint64_t{start} + t > read_last ? read_last : start + t;
        const std::uint32_t a = c == 0 ? 0 : c - 1, b = c == last ? c : c + 1;
        const float inv_h = b > a ? fps / static_cast<float>(b - a) : 0.0f;  // 1 / ((b - a) dt)
        detail::front_fk(parents, offsets, J, poses.local_rotations + std::size_t{a} * J, fr[0]);
        detail::front_fk(parents, offsets, J, poses.local_rotations + std::size_t{c} * J, fr[1]);
        detail::front_fk(parents, offsets, J, poses.local_rotations + std::size_t{b} * J, fr[2]);
        const detail::front_frame &A = fr[0], &M = fr[1], &B = fr[2];
        for (std::uint32_t j = 0; j < J; ++j) {
            float* o = local + (std::size_t{t} * J + j) * 15;
            for (int k = 0; k < 3; ++k) o[k] = M.P[3 * j + k];
            for (int k = 0; k < 3; ++k) o[3 + k] = (B.P[3 * j + k] - A.P[3 * j + k]) * inv_h;
            for (int k = 0; k < 6; ++k) o[6 + k] = M.G[9 * j + k];  // rows-6D: the first two rows
            float D[9], Wm[9];
            for (int k = 0; k < 9; ++k) D[k] = (B.L[9 * j + k] - A.L[9 * j + k]) * inv_h;
            const float* R = M.L + 9 * j;
            for (int row = 0; row < 3; ++row)
                for (int col = 0; col < 3; ++col)
                    Wm[3 * row + col] = D[3 * row] * R[3 * col] + D[3 * row + 1] * R[3 * col + 1] + D[3 * row + 2] * R[3 * col + 2];
            o[12] = (Wm[7] - Wm[5]) / 2.0f;
            o[13] = (Wm[2] - Wm[6]) / 2.0f;
            o[14] = (Wm[3] - Wm[1]) / 2.0f;
        }
        float* g = global + std::size_t{t} * C;
        for (int k = 0; k < 6; ++k) g[k] = M.R[k];
        if (C == 9) {
            const float fx = M.R[2], fz = M.R[0] * M.R[4] - M.R[1] * M.R[3];  // R02, and R22 = (row 0 x row 1)_z
            const float n = std::sqrt(fx * fx + fz * fz);
            const float cs = n > 1e-6f ? fz / n : 1.0f, sn = n > 1e-6f ? fx / n : 0.0f;
            const glm::vec3 va = poses.root_translations[a], vb = poses.root_translations[b];
            const float v0 = (vb.x - va.x) * inv_h, v1 = (vb.y - va.y) * inv_h, v2 = (vb.z - va.z) * inv_h;
            g[6] = cs * v0 - sn * v2;
            g[7] = v1;
            g[8] = sn * v0 + cs * v2;
        }
    }
    return r;
}

inline std::size_t encode_window_workspace_size_bytes(const model& m) noexcept {
    if (!m.valid()) return 0;
    const std::size_t el = encoder_workspace_size_bytes(m, encoder_id::local), eg = encoder_workspace_size_bytes(m, encoder_id::global);
    const std::size_t ef = encoder_features_workspace_size_bytes(m);
    std::size_t scratch = el > eg ? el : eg;
    scratch = scratch > ef ? scratch : ef;
    const std::size_t feats = round_floats(encoder_input_floats(m, encoder_id::local)) +
                              round_floats(encoder_input_floats(m, encoder_id::global));
    return feats * sizeof(float) + cache_line_bytes + scratch;
}

inline result encode_window(const model& m, const pose_view& poses, std::uint32_t start, float* z_l, std::size_t z_l_size,
                            float* z_g, std::size_t z_g_size, void* workspace, std::size_t workspace_bytes,
                            std::uint32_t window_frames) noexcept {
    result r;
    if (!detail::front_model(m, r)) return r;
    if (z_l == nullptr || z_g == nullptr || workspace == nullptr)
        return detail::fail(r, status::null_argument).text("null z_l, z_g or workspace"), r;
    const encoder_program& lp = m.encoder(encoder_id::local);
    const encoder_program& gp = m.encoder(encoder_id::global);
    if (z_l_size != lp.output_size || z_g_size != gp.output_size)
        return detail::fail(r, status::bad_latent_size).text("z_l / z_g hold ").num(z_l_size).text(" / ").num(z_g_size)
                   .text(" floats, the encoders give ").num(lp.output_size).text(" / ").num(gp.output_size),
               r;
    const std::size_t need = encode_window_workspace_size_bytes(m);
    if (workspace_bytes < need) return detail::fail(r, status::buffer_too_small).text("workspace below encode_window_workspace_size_bytes"), r;
    const std::size_t nl = encoder_input_floats(m, encoder_id::local), ng = encoder_input_floats(m, encoder_id::global);
    float* xl = static_cast<float*>(align_up(workspace));
    float* xg = xl + round_floats(nl);
    unsigned char* scratch = reinterpret_cast<unsigned char*>(xg + round_floats(ng));
    const std::size_t scratch_bytes = workspace_bytes - static_cast<std::size_t>(scratch - static_cast<unsigned char*>(workspace));
    r = encoder_features(m, poses, start, xl, nl, xg, ng, scratch, scratch_bytes, window_frames);
    if (!r) return r;
    status s = encode(m, encoder_id::local, xl, nl, scratch, scratch_bytes, z_l);
    if (s != status::ok) return detail::fail(r, s).text("local encoder: ").text(status_name(s)), r;
    s = encode(m, encoder_id::global, xg, ng, scratch, scratch_bytes, z_g);
    if (s != status::ok) return detail::fail(r, s).text("global encoder: ").text(status_name(s)), r;
    return r;
}

inline std::size_t window_count(std::size_t frames, std::uint32_t window, std::uint32_t stride) noexcept {
    if (frames <= window || stride == 0) return 1;
    const std::size_t last = frames - window;
    return (last + stride - 1) / stride + 1;  // 0, stride, ... below last, then last
}

inline std::size_t window_starts(std::size_t frames, std::uint32_t window, std::uint32_t stride, std::uint32_t* starts,
                                 std::size_t capacity) noexcept {
    const std::size_t n = window_count(frames, window, stride);
    if (starts == nullptr) return n;
    for (std::size_t k = 0; k < n && k < capacity; ++k)
        starts[k] = static_cast<std::uint32_t>(k + 1 == n && n > 1 ? frames - window : k * std::size_t{stride});
    return n;
}

inline double window_frame(std::size_t output_frame, double output_fps, double model_fps, std::uint32_t start) noexcept {
    const double u = static_cast<double>(output_frame) / output_fps * model_fps - static_cast<double>(start);
    const double nearest = std::round(u);
    return std::fabs(u - nearest) < 1e-9 ? nearest : u;  // model frames exactly, whatever the rounding (or FMA contraction)
}

inline double window_weight(double u, std::uint32_t window, std::size_t index, std::size_t count) noexcept {
    const double half = 0.5 * window;
    if ((index == 0 && u <= half) || (index + 1 == count && u >= half)) return 1.0;
    if (u < 0.0 || u > window) return 0.0;
    const double s = std::sin(3.14159265358979323846 * (u + 0.5) / window);
    return s * s;
}

namespace detail {
constexpr std::uint32_t clip_pass_frames = 128;  // frames per decode pass of reconstruct_clip

// The regions of reconstruct_clip's workspace, in floats (each rounded to 16 floats); `base` null: sizes only.
struct clip_regions {
    float *wsum, *qacc, *racc, *pacc, *vacc, *hacc, *traj, *zl, *zg, *binding, *times, *wts, *idx, *lq, *lp, *rr, *gh;
    std::size_t floats = 0;
    clip_regions(const model& m, std::uint32_t N, float* base) noexcept {
        const std::size_t J = m.arch().num_joints, C = clip_pass_frames;
        auto take = [&](std::size_t n) {
            float* p = base ? base + floats : nullptr;
            floats += round_floats(n);
            return p;
        };
        wsum = take(N);
        qacc = take(std::size_t{N} * J * 4);
        racc = take(std::size_t{N} * 4);
        pacc = take(std::size_t{N} * J * 3);
        vacc = take(std::size_t{N} * 3);
        hacc = take(N);
        traj = take(std::size_t{N} * 3);
        zl = take(m.arch().z_l_size);
        zg = take(m.arch().z_g_size);
        binding = take(binding_size_bytes(m) / sizeof(float));
        times = take(C);
        wts = take(C);
        idx = take(C);  // output frame indices, stored as std::uint32_t
        lq = take(C * J * 4);
        lp = take(C * J * 3);
        rr = take(C * 9);
        gh = take(C * m.arch().global_out);
    }
};

inline void quat_accumulate(float* acc, const float* q, float w, bool first) noexcept {
    if (first) {
        for (int k = 0; k < 4; ++k) acc[k] = w * q[k];
        return;
    }
    const float d = acc[0] * q[0] + acc[1] * q[1] + acc[2] * q[2] + acc[3] * q[3];
    const float s = d < 0.0f ? -w : w;
    for (int k = 0; k < 4; ++k) acc[k] += s * q[k];
}

inline glm::quat quat_normalised(const float* acc) noexcept {
    const float n = std::sqrt(acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2] + acc[3] * acc[3]);
    glm::quat q;
    q.w = 1.0f;
    q.x = q.y = q.z = 0.0f;
    if (!(n > 0.0f)) return q;
    const float s = acc[0] < 0.0f ? -1.0f / n : 1.0f / n;  // w >= 0
    q.w = acc[0] * s;
    q.x = acc[1] * s;
    q.y = acc[2] * s;
    q.z = acc[3] * s;
    return q;
}
}  // namespace detail

inline std::size_t reconstruct_clip_workspace_size_bytes(const model& m, std::uint32_t output_frames) noexcept {
    if (!m.valid()) return 0;
    const detail::clip_regions g(m, output_frames, nullptr);
    return g.floats * sizeof(float) + cache_line_bytes + batch_workspace_size_bytes(m, detail::clip_pass_frames) +
           encode_window_workspace_size_bytes(m);
}

inline result reconstruct_clip(const model& m, const pose_view& poses, const clip_options& opt, const clip_span& out,
                               void* workspace, std::size_t workspace_bytes) noexcept {
    result r;
    if (!detail::front_model(m, r)) return r;
    const architecture& a = m.arch();
    const segment_info* s_root = a.find_segment(channel_meaning::root_orientation_6d);
    const segment_info* s_vel = a.find_segment(channel_meaning::root_velocity);
    const segment_info* s_h = a.find_segment(channel_meaning::root_height);
    if (!s_root || !s_vel || !s_h || s_vel->head != head_id::global || s_h->head != head_id::global)
        return detail::fail(r, status::bad_argument).text("the model's global head lacks root orientation, velocity or height"), r;
    if (out.local_rotations == nullptr || out.root_translations == nullptr || workspace == nullptr)
        return detail::fail(r, status::null_argument).text("null clip_span local_rotations / root_translations or workspace"), r;
    if (out.frames == 0) return detail::fail(r, status::bad_argument).text("clip_span has no frames"), r;
    if (!std::isfinite(opt.fps) || opt.fps < 0.0f) return detail::fail(r, status::bad_argument).text("clip_options fps is negative or not finite"), r;
    if (workspace_bytes < reconstruct_clip_workspace_size_bytes(m, out.frames))
        return detail::fail(r, status::buffer_too_small).text("workspace below reconstruct_clip_workspace_size_bytes"), r;
    if (!detail::front_poses(m, poses, 0, poses.frames == 0 ? 0 : poses.frames - 1, r)) return r;

    const std::uint32_t J = a.num_joints, N = out.frames, T = poses.frames, W = m.encoder(encoder_id::local).input_frames;
    const double model_fps = static_cast<double>(a.fps), fps = opt.fps > 0.0f ? static_cast<double>(opt.fps) : model_fps;
    float* base = static_cast<float*>(align_up(workspace));
    const detail::clip_regions g(m, N, base);
    unsigned char* decode_ws = reinterpret_cast<unsigned char*>(base + g.floats);
    const std::size_t decode_bytes = batch_workspace_size_bytes(m, detail::clip_pass_frames);
    unsigned char* encode_ws = decode_ws + decode_bytes;
    const std::size_t encode_bytes = workspace_bytes - static_cast<std::size_t>(encode_ws - static_cast<unsigned char*>(workspace));
    for (std::size_t k = 0; k < N; ++k) g.wsum[k] = g.hacc[k] = 0.0f;
    for (std::size_t k = 0; k < std::size_t{N} * J * 4; ++k) g.qacc[k] = 0.0f;
    for (std::size_t k = 0; k < std::size_t{N} * J * 3; ++k) g.pacc[k] = 0.0f;
    for (std::size_t k = 0; k < std::size_t{N} * 4; ++k) g.racc[k] = 0.0f;
    for (std::size_t k = 0; k < std::size_t{N} * 3; ++k) g.vacc[k] = 0.0f;
    std::uint32_t* idx = reinterpret_cast<std::uint32_t*>(g.idx);
    glm::quat* lq = reinterpret_cast<glm::quat*>(g.lq);
    glm::vec3* lp = reinterpret_cast<glm::vec3*>(g.lp);
    glm::mat3* rr = reinterpret_cast<glm::mat3*>(g.rr);

    const std::size_t K = window_count(T, W, opt.stride);
    latent_binding b;
    // Decodes the n collected frames and adds them to the accumulators.
    auto flush = [&](std::uint32_t n) -> status {
        decode_job job;
        job.bindings = &b;
        job.t = g.times;
        job.count = n;
        job.workspace = decode_ws;
        job.workspace_bytes = decode_bytes;
        job.outputs.local_quaternions = lq;
        job.outputs.positions = lp;
        job.outputs.root_orientation = rr;
        job.outputs.global_head = g.gh;
        const status st = job.run();
        if (st != status::ok) return st;
        for (std::uint32_t q = 0; q < n; ++q) {
            const std::size_t i = idx[q];
            const float w = g.wts[q];
            const bool first = g.wsum[i] == 0.0f;
            for (std::uint32_t j = 1; j < J; ++j) {
                const glm::quat& x = lq[std::size_t{q} * J + j];
                const float qq[4] = {x.w, x.x, x.y, x.z};
                detail::quat_accumulate(&g.qacc[(i * J + j) * 4], qq, w, first);
            }
            for (std::uint32_t j = 0; j < J; ++j)
                for (int c = 0; c < 3; ++c) g.pacc[(i * J + j) * 3 + c] += w * lp[std::size_t{q} * J + j][c];
            float R[9], rq[4];
            rot::from_glm(rr[q], R);
            rot::quat_from_matrix(R, rq);
            detail::quat_accumulate(&g.racc[i * 4], rq, w, first);
            const float* h = g.gh + std::size_t{q} * a.global_out;
            for (int c = 0; c < 3; ++c) g.vacc[i * 3 + c] += w * h[s_vel->first + c];
            g.hacc[i] += w * h[s_h->first];
            g.wsum[i] += w;
        }
        return status::ok;
    };
    for (std::size_t k = 0; k < K; ++k) {
        const std::uint32_t s0 = static_cast<std::uint32_t>(k + 1 == K && K > 1 ? T - W : k * std::size_t{opt.stride});
        r = encode_window(m, poses, s0, g.zl, a.z_l_size, g.zg, a.z_g_size, encode_ws, encode_bytes);
        if (!r) return r;
        r = bind(m, g.zl, a.z_l_size, g.zg, a.z_g_size, g.binding, binding_size_bytes(m), b);
        if (!r) return r;
        std::uint32_t n = 0;
        for (std::uint32_t i = 0; i < N; ++i) {
            const double u = window_frame(i, fps, model_fps, s0);
            const double w = window_weight(u, W, k, K);
            if (!(w > 0.0)) continue;
            g.times[n] = frame_to_t(m, u);
            g.wts[n] = static_cast<float>(w);
            idx[n] = i;
            if (++n == detail::clip_pass_frames) {
                const status st = flush(n);
                if (st != status::ok) return detail::fail(r, st).text("decode: ").text(status_name(st)), r;
                n = 0;
            }
        }
        if (n > 0) {
            const status st = flush(n);
            if (st != status::ok) return detail::fail(r, st).text("decode: ").text(status_name(st)), r;
        }
    }
    for (std::uint32_t i = 0; i < N; ++i) {
        const float ws = g.wsum[i];
        if (!(ws > 0.0f)) return detail::fail(r, status::bad_argument).text("output frame ").num(i).text(" is covered by no window"), r;
        out.local_rotations[std::size_t{i} * J] = detail::quat_normalised(&g.racc[std::size_t{i} * 4]);
        for (std::uint32_t j = 1; j < J; ++j)
            out.local_rotations[std::size_t{i} * J + j] = detail::quat_normalised(&g.qacc[(std::size_t{i} * J + j) * 4]);
        if (out.positions != nullptr)
            for (std::uint32_t j = 0; j < J; ++j) {
                const float* p = &g.pacc[(std::size_t{i} * J + j) * 3];
                out.positions[std::size_t{i} * J + j] = glm::vec3(p[0] / ws, p[1] / ws, p[2] / ws);
            }
        for (int c = 0; c < 3; ++c) g.vacc[std::size_t{i} * 3 + c] /= ws;
        g.hacc[i] /= ws;
        if (out.root_velocity != nullptr)
            out.root_velocity[i] = glm::vec3(g.vacc[std::size_t{i} * 3], g.vacc[std::size_t{i} * 3 + 1], g.vacc[std::size_t{i} * 3 + 2]);
    }
    const glm::vec3 o0 = poses.root_translations[0];
    const float origin[3] = {o0.x, o0.y, o0.z};
    const status st = integrate_root_trajectory(g.vacc, g.hacc, N, m.skeleton().up_axis, static_cast<float>(1.0 / fps), origin, g.traj);
    if (st != status::ok) return detail::fail(r, st).text("root trajectory: ").text(status_name(st)), r;
    for (std::uint32_t i = 0; i < N; ++i)
        out.root_translations[i] = glm::vec3(g.traj[std::size_t{i} * 3], g.traj[std::size_t{i} * 3 + 1], g.traj[std::size_t{i} * 3 + 2]);
    return r;
}

}  // namespace nemf
