// The tools tests' shared input: the shipped model and one CMU clip prepared at 30 fps (prepare_cmu).
#pragma once

#include <doctest/doctest.h>

#include <fstream>
#include <string>

#include "motion/bvh.hpp"
#include "motion/motion_prep.hpp"
#include "nemf/nemf.hpp"
#include "test_support.hpp"

#ifndef NEMF_SHARED_DIR
#define NEMF_SHARED_DIR "../shared"
#endif

namespace nemf_test {

// models/default.nemf into `bytes` / `m`, and ../shared/data/mocap/cmu_mb/CLIP.bvh read and prepared;
// false (the caller skips, with a message) when the clip is absent.
inline bool load_model_and_clip(const char* clip_name, aligned_buffer& bytes, nemf::model& m,
                                nemf::motion::bvh_clip& clip, nemf::motion::prepared_clip& prep) {
    const std::string clip_path = std::string(NEMF_SHARED_DIR) + "/data/mocap/cmu_mb/" + clip_name + ".bvh";
    if (!std::ifstream(clip_path).good()) {
        MESSAGE("skipped: " << clip_path << " is absent");
        return false;
    }
    REQUIRE(read_file(std::string(NEMF_SOURCE_DIR) + "/models/default.nemf", bytes));
    REQUIRE(nemf::model::create(bytes.data(), bytes.size(), m).ok());
    REQUIRE(nemf::motion::read_bvh_file(clip_path, clip).ok);
    REQUIRE(nemf::motion::prepare_cmu(clip, prep, 30.0).ok);
    return true;
}

}  // namespace nemf_test
