// The shipped model end to end in C++: BVH -> features (tools/motion) -> encode -> bind -> decode_frame,
// on the validation clips the training tool held out. The mean position error must equal the one the
// training tool measured in PyTorch for the saved checkpoint (models/default_train_report.json), which
// ties the C++ encoders, decoder and FK to the trained network. MPE is the paper's metric (truth: FK of the
// clip's true local rotations on the model's skeleton, reconstruct.hpp's fk_root_relative); when the
// report has it, the MPE against each clip's own captured skeleton (features `pos`) is checked too.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "motion/bvh.hpp"
#include "motion/motion_prep.hpp"
#include "motion/reconstruct.hpp"
#include "nemf/nemf.hpp"
#include "test_support.hpp"

#ifndef NEMF_SHARED_DIR
#define NEMF_SHARED_DIR "../shared"
#endif

TEST_CASE("shipped model: C++ reconstruction error on the validation clips equals the training tool's") {
    const char* expected_env = std::getenv("NEMF_EXPECTED_MPE_CM");
    const char* clips_env = std::getenv("NEMF_VALIDATION_CLIPS");
    REQUIRE_MESSAGE(expected_env != nullptr, "run through CTest (it passes the training report's numbers)");
    REQUIRE(clips_env != nullptr);
    const double expected = std::atof(expected_env);
    const char* expected_own_env = std::getenv("NEMF_EXPECTED_MPE_OWN_SKELETON_CM");

    nemf_test::aligned_buffer bytes;
    REQUIRE(nemf_test::read_file(std::string(NEMF_SOURCE_DIR) + "/models/default.nemf", bytes));
    nemf::model m;
    const nemf::result r = nemf::model::create(bytes.data(), bytes.size(), m);
    REQUIRE_MESSAGE(r.ok(), r.message);
    const nemf::encoder_program& lp = m.encoder(nemf::encoder_id::local);
    const nemf::encoder_program& gp = m.encoder(nemf::encoder_id::global);
    REQUIRE(lp.present);
    REQUIRE(gp.present);
    const std::uint32_t J = m.arch().num_joints, W = lp.input_frames;
    REQUIRE(lp.input_channels == 15 * J);

    std::vector<float> z_l(lp.output_size), z_g(gp.output_size), binding(nemf::binding_size_bytes(m) / 4);
    nemf_test::aligned_buffer ws(nemf::workspace_size_bytes(m));
    std::vector<glm::vec3> pos(J);
    REQUIRE(m.has_skeleton());
    const std::vector<int> parents(m.skeleton().parents, m.skeleton().parents + J);
    const std::vector<double> offsets(m.skeleton().offsets, m.skeleton().offsets + std::size_t{J} * 3);

    double err = 0.0, err_own = 0.0;
    std::size_t count = 0, windows = 0;
    std::stringstream names(clips_env);
    std::string name;
    while (std::getline(names, name, ';')) {
        nemf::motion::bvh_clip clip;
        const auto br = nemf::motion::read_bvh_file(std::string(NEMF_SHARED_DIR) + "/data/mocap/cmu_mb/" + name + ".bvh", clip);
        REQUIRE_MESSAGE(br.ok, br.message);
        nemf::motion::prepared_clip prep;
        const auto pr = nemf::motion::prepare_cmu(clip, prep, double(m.arch().fps));
        REQUIRE_MESSAGE(pr.ok, pr.message);
        const auto& f = prep.features;
        const auto* p = f.find("pos");
        const auto* rotmat = f.find("rotmat");
        REQUIRE(p != nullptr);
        REQUIRE(rotmat != nullptr);
        REQUIRE(prep.poses.skel.parents == parents);
        std::vector<double> pos_model;  // the truth of MPE: the clip's true rotations on the model's skeleton
        nemf::motion::fk_root_relative(rotmat->data.data(), f.frames, parents, offsets, pos_model);
        for (std::size_t s = 0; s + W <= f.frames; s += W / 2) {
            const auto er = nemf::motion::encode_window(m, f, static_cast<long long>(s), z_l, z_g);
            REQUIRE_MESSAGE(er.ok, er.message);
            nemf::latent_binding b;
            REQUIRE(nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), binding.data(), binding.size() * 4, b).ok());
            nemf::frame_outputs out;
            out.positions = pos.data();
            for (std::uint32_t t = 0; t < W; ++t) {
                REQUIRE(nemf::decode_frame(b, nemf::frame_to_t(m, t), ws.data(), ws.size(), out) == nemf::status::ok);
                for (std::uint32_t j = 0; j < J; ++j) {
                    const double* g = &pos_model[((s + t) * J + j) * 3];
                    const double dx = pos[j].x - g[0], dy = pos[j].y - g[1], dz = pos[j].z - g[2];
                    err += std::sqrt(dx * dx + dy * dy + dz * dz);
                    const double* o = &p->data[((s + t) * J + j) * 3];
                    const double ox = pos[j].x - o[0], oy = pos[j].y - o[1], oz = pos[j].z - o[2];
                    err_own += std::sqrt(ox * ox + oy * oy + oz * oz);
                    ++count;
                }
            }
            ++windows;
        }
    }
    const double mpe_cm = 100.0 * err / double(count), mpe_own_cm = 100.0 * err_own / double(count);
    MESSAGE("shipped model, " << windows << " validation windows: C++ MPE " << mpe_cm << " cm, training tool (PyTorch) "
                              << expected << " cm; against the clips' own skeletons: C++ " << mpe_own_cm << " cm, PyTorch "
                              << std::string(expected_own_env ? expected_own_env : "(not in the report)") << " cm");
    CHECK(windows > 0);
    CHECK(std::fabs(mpe_cm - expected) < 0.01);
    if (expected_own_env) CHECK(std::fabs(mpe_own_cm - std::atof(expected_own_env)) < 0.01);
}
