// libFuzzer target: any byte string through the BVH reader; an accepted clip must write and read
// back identically (17 significant digits round-trip doubles exactly) and go through the
// preparation steps that take any skeleton (pose sequence, resampling, root-only features).
// ASan/UBSan turn out-of-bounds reads or undefined behaviour into crashes the fuzzer reports.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include "motion/bvh.hpp"
#include "motion/motion_prep.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    namespace mo = nemf::motion;
    std::vector<char> exact(data, data + size);  // exactly `size` bytes: reads past the end hit the redzone
    mo::bvh_clip clip;
    if (!mo::parse_bvh(exact.data(), exact.size(), clip).ok) return 0;

    std::string text;
    mo::write_options o;
    o.precision = 17;
    if (mo::write_bvh(clip, text, o).ok) {
        mo::bvh_clip back;
        const mo::bvh_result r = mo::parse_bvh(text.data(), text.size(), back);
        if (!r.ok || back.joints.size() != clip.joints.size() || back.motion != clip.motion ||
            back.frame_time != clip.frame_time)
            std::abort();
        for (std::size_t j = 0; j < clip.joints.size(); ++j)
            if (back.joints[j].name != clip.joints[j].name || back.joints[j].parent != clip.joints[j].parent ||
                back.joints[j].channels != clip.joints[j].channels)
                std::abort();
    }

    mo::pose_sequence s, rs, sub;
    if (!mo::to_pose_sequence(clip, s).ok || s.frames == 0 || s.frames * s.joints() > 100000) return 0;
    if (s.fps > 1e4 || s.fps < 1.0) return 0;  // keep the resampled length small
    if (!mo::resample(s, 30.0, rs).ok) return 0;
    if (!mo::select_joints(rs, {rs.skel.names[0]}, sub).ok) return 0;
    mo::feature_options fo;
    fo.contact_joints = {sub.skel.names[0]};
    fo.contact_heights = {0.1};
    fo.floor_joints = {sub.skel.names[0]};
    mo::motion_features f;
    mo::compute_features(sub, f, fo);
    return 0;
}
