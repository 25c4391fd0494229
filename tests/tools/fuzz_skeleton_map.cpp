// libFuzzer target: any byte string as a skeleton map (motion/skeleton_map_json.hpp parse_skeleton_map, what the
// tools run on a blob's SMAP text and on --skeleton-map files); an accepted map is used to prepare a small
// synthetic clip whose joints are the map's source joints. ASan/UBSan turn out-of-bounds reads or undefined
// behaviour into crashes the fuzzer reports; a parse must never throw (nlohmann's exceptions are off here).
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "motion/bvh.hpp"
#include "motion/motion_prep.hpp"
#include "motion/skeleton_map_json.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    namespace mo = nemf::motion;
    const std::vector<char> exact(data, data + size);  // exactly `size` bytes: reads past the end hit the redzone
    mo::skeleton_map map;
    if (!mo::parse_skeleton_map(exact.data(), exact.size(), map).ok) return 0;
    if (map.source.size() > 64) return 0;
    // A chain of the map's source joints (each the child of the one before), 3 frames at 30 fps.
    std::string text = "HIERARCHY\n";
    for (std::size_t j = 0; j < map.source.size(); ++j) {
        for (char c : map.source[j])
            if (c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '{' || c == '}' || c == '\0') return 0;
        text += (j == 0 ? "ROOT " : "JOINT ") + map.source[j] + "\n{\nOFFSET 0 1 0\nCHANNELS " +
                (j == 0 ? "6 Xposition Yposition Zposition" : "3") + " Zrotation Xrotation Yrotation\n";
    }
    text += "End Site\n{\nOFFSET 0 1 0\n}\n";
    for (std::size_t j = 0; j < map.source.size(); ++j) text += "}\n";
    const std::size_t channels = 3 + 3 * map.source.size();
    text += "MOTION\nFrames: 3\nFrame Time: 0.0333333\n";
    for (int f = 0; f < 3; ++f) {
        for (std::size_t c = 0; c < channels; ++c) text += std::to_string(0.5 * f + 0.25 * double(c)) + " ";
        text += "\n";
    }
    mo::bvh_clip clip;
    if (!mo::parse_bvh(text.data(), text.size(), clip).ok) return 0;
    mo::prepared_clip prep;
    mo::prepare(clip, map, prep, 30.0);  // may fail (a map naming no floor joints a clip has, ...): never crash
    return 0;
}
