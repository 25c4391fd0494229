// Encode poses held in memory: decode the prior's mean (the PRIO mean, or z = 0 without one) into one window of poses (local joint
// rotations as quaternions, the root's world orientation and its integrated world path), encode those poses
// back to latents with nemf::encode_window (include/nemf/motion.hpp), decode the latents again and print
// the round-trip error (root-relative joint positions and local rotations, decode 2 against decode 1).
// That error is the model's (its encoders on the decoder's own motion); the library's encoder input is
// checked against the tools' double-precision features in tests/tools/test_motion_front.cpp.
//   nemf_example_encode_poses MODEL.nemf
#include <cmath>
#include <cstdio>
#include <fstream>
#include <vector>

#include <nemf/nemf.hpp>

namespace {
struct alignas(64) cache_line {  // model::create needs 16-byte alignment
    unsigned char bytes[64];
};

// Decodes `frames` frames at the model's fps (t = frame_to_t(m, i)) of the latents z_l, z_g.
bool decode(const nemf::model& m, const std::vector<float>& z_l, const std::vector<float>& z_g, std::uint32_t frames,
            std::vector<glm::quat>& local, std::vector<glm::vec3>& pos, std::vector<glm::mat3>& root,
            std::vector<float>& global_head) {
    const nemf::architecture& a = m.arch();
    std::vector<float> binding(nemf::binding_size_bytes(m) / sizeof(float) + 1);
    nemf::latent_binding b;
    nemf::result r = nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), binding.data(),
                                binding.size() * sizeof(float), b);
    if (!r) {
        std::fprintf(stderr, "bind: %s\n", r.message);
        return false;
    }
    std::vector<float> t(frames);
    for (std::uint32_t i = 0; i < frames; ++i) t[i] = nemf::frame_to_t(m, i);
    local.assign(std::size_t{frames} * a.num_joints, glm::quat());
    pos.assign(std::size_t{frames} * a.num_joints, glm::vec3(0.0f));
    root.assign(frames, glm::mat3(1.0f));
    global_head.assign(std::size_t{frames} * a.global_out, 0.0f);
    std::vector<unsigned char> ws(nemf::batch_workspace_size_bytes(m, frames));
    nemf::decode_job job;
    job.bindings = &b;
    job.t = t.data();
    job.count = frames;
    job.workspace = ws.data();
    job.workspace_bytes = ws.size();
    job.outputs.local_quaternions = local.data();
    job.outputs.positions = pos.data();
    job.outputs.root_orientation = root.data();
    job.outputs.global_head = global_head.data();
    const nemf::status s = job.run();
    if (s != nemf::status::ok) {
        std::fprintf(stderr, "decode: %s\n", nemf::status_name(s));
        return false;
    }
    return true;
}
}  // namespace

int main(int argc, char** argv) {
    if (argc != 2) {
        std::fprintf(stderr, "usage: %s MODEL.nemf\n", argv[0]);
        return 2;
    }
    std::ifstream file(argv[1], std::ios::binary | std::ios::ate);
    if (!file) {
        std::fprintf(stderr, "cannot open %s\n", argv[1]);
        return 2;
    }
    const std::size_t size = static_cast<std::size_t>(file.tellg());
    std::vector<cache_line> storage((size + sizeof(cache_line) - 1) / sizeof(cache_line));
    file.seekg(0);
    if (!file.read(reinterpret_cast<char*>(storage.data()), static_cast<std::streamsize>(size))) return 2;
    nemf::model model;
    nemf::result r = nemf::model::create(storage.data()->bytes, size, model);
    if (!r) {
        std::fprintf(stderr, "bad model: %s (%s)\n", r.message, nemf::status_name(r.code));
        return 1;
    }
    const nemf::architecture& a = model.arch();
    const nemf::encoder_program& lp = model.encoder(nemf::encoder_id::local);
    const nemf::segment_info* s_vel = a.find_segment(nemf::channel_meaning::root_velocity);
    const nemf::segment_info* s_h = a.find_segment(nemf::channel_meaning::root_height);
    if (!lp.present || !model.has_skeleton() || s_vel == nullptr || s_h == nullptr || s_vel->head != nemf::head_id::global ||
        s_h->head != nemf::head_id::global) {
        std::fprintf(stderr, "the model needs encoders, a skeleton and a global head with root velocity and height\n");
        return 1;
    }
    const std::uint32_t J = a.num_joints, W = lp.input_frames;

    // 1. Poses from the prior's mean: joint 0's rotation is the root's world orientation, the root path is
    //    the decoded root velocity integrated from the origin with the decoded height.
    //    The prior's mean is the blob's PRIO mean (the training latents' mean) when it has one, else z = 0.
    std::vector<float> z_l(a.z_l_size, 0.0f), z_g(a.z_g_size, 0.0f);
    if (model.has_prior()) {
        for (std::uint32_t i = 0; i < a.z_l_size; ++i) z_l[i] = model.prior().mean[i];
        for (std::uint32_t i = 0; i < a.z_g_size; ++i) z_g[i] = model.prior().mean[a.z_l_size + i];
    }
    std::vector<glm::quat> q1;
    std::vector<glm::vec3> p1;
    std::vector<glm::mat3> root1;
    std::vector<float> gh;
    if (!decode(model, z_l, z_g, W, q1, p1, root1, gh)) return 1;
    std::vector<glm::quat> poses(q1);
    std::vector<float> vel(std::size_t{W} * 3), height(W);
    for (std::uint32_t i = 0; i < W; ++i) {
        poses[std::size_t{i} * J] = nemf::matrix_to_quat(root1[i]);
        for (int c = 0; c < 3; ++c) vel[std::size_t{i} * 3 + c] = gh[std::size_t{i} * a.global_out + s_vel->first + c];
        height[i] = gh[std::size_t{i} * a.global_out + s_h->first];
    }
    std::vector<float> traj(std::size_t{W} * 3);
    const float origin[3] = {0.0f, 0.0f, 0.0f};
    if (nemf::integrate_root_trajectory(vel.data(), height.data(), W, model.skeleton().up_axis, 1.0f / a.fps, origin,
                                        traj.data()) != nemf::status::ok)
        return 1;
    std::vector<glm::vec3> path(W);
    for (std::uint32_t i = 0; i < W; ++i) path[i] = glm::vec3(traj[3 * i], traj[3 * i + 1], traj[3 * i + 2]);

    // 2. The poses back to latents.
    nemf::pose_view view;
    view.frames = W;
    view.joints = J;
    view.local_rotations = poses.data();
    view.root_translations = path.data();
    std::vector<float> e_l(a.z_l_size), e_g(a.z_g_size);
    std::vector<unsigned char> ws(nemf::encode_window_workspace_size_bytes(model));
    r = nemf::encode_window(model, view, 0, e_l.data(), e_l.size(), e_g.data(), e_g.size(), ws.data(), ws.size());
    if (!r) {
        std::fprintf(stderr, "encode_window: %s (%s)\n", r.message, nemf::status_name(r.code));
        return 1;
    }

    // 3. Decode again and compare.
    std::vector<glm::quat> q2;
    std::vector<glm::vec3> p2;
    std::vector<glm::mat3> root2;
    if (!decode(model, e_l, e_g, W, q2, p2, root2, gh)) return 1;
    double pe = 0.0, re = 0.0;
    for (std::uint32_t i = 0; i < W; ++i)
        for (std::uint32_t j = 0; j < J; ++j) {
            const std::size_t k = std::size_t{i} * J + j;
            const glm::vec3 d = p2[k] - p1[k];
            pe += std::sqrt(double(d.x) * d.x + double(d.y) * d.y + double(d.z) * d.z);
            if (j > 0)
                re += nemf::geodesic_angle(nemf::quat_to_matrix(q1[k]), nemf::quat_to_matrix(q2[k])) * 180.0 / 3.14159265358979;
        }
    pe = 100.0 * pe / (double(W) * J);
    re = J > 1 ? re / (double(W) * (J - 1)) : 0.0;
    std::printf("%u frames at %g fps, %u joints: decode(encode(decode(z))) vs decode(z), z = %s: mean joint position "
                "error %.3f cm, mean local rotation error %.3f deg\n",
                W, double(a.fps), J, model.has_prior() ? "the PRIO mean" : "0", pe, re);
    return std::isfinite(pe) && std::isfinite(re) ? 0 : 1;
}
