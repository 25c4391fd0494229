// Writes the prepared features (the authors' encoder inputs) and normalisation statistics of one CMU clip
// in motion_prep.hpp's text exchange format, for the Python cross-check (test_motion.CrossCheck).
// The optional frame rate (e.g. 45) exercises slerp between source frames, which 120 -> 30 never
// needs; a fourth argument "mirror" dumps the left-right mirror image (mirror_prepared), "map=MAP.json" prepares
// the clip with that skeleton map (motion/skeleton_map_json.hpp; builds with nlohmann/json only) instead of
// the CMU one. Exit 77 (CTest: skipped) when the clip is absent.
#include <cstdio>
#include <cstdlib>
#include <string>
#include <utility>

#include "motion/bvh.hpp"
#include "motion/motion_prep.hpp"
#if __has_include(<nlohmann/json.hpp>)
#include "motion/skeleton_map_json.hpp"
#define NEMF_DUMP_MAPS 1
#endif

int main(int argc, char** argv) {
    const std::string opt = argc == 5 ? argv[4] : "";
    if (argc < 3 || argc > 5 || (argc == 5 && opt != "mirror" && opt.compare(0, 4, "map=") != 0)) {
        std::fprintf(stderr, "usage: motion_features_dump CLIP.bvh OUT.txt [FPS (default 30)] [mirror | map=MAP.json]\n");
        return 2;
    }
    if (std::FILE* probe = std::fopen(argv[1], "rb")) {
        std::fclose(probe);
    } else {
        std::printf("skipped: %s is absent (set NEMF_SHARED_DIR)\n", argv[1]);
        return 77;
    }
    namespace mo = nemf::motion;
    mo::bvh_clip clip;
    const mo::bvh_result r = mo::read_bvh_file(argv[1], clip);
    if (!r) {
        std::fprintf(stderr, "%s\n", r.message.c_str());
        return 1;
    }
    mo::prepared_clip prep;
    const double fps = argc >= 4 ? std::atof(argv[3]) : 30.0;
    mo::prep_result p;
    if (opt.compare(0, 4, "map=") == 0) {
#ifdef NEMF_DUMP_MAPS
        mo::skeleton_map map;
        p = mo::read_skeleton_map_file(opt.substr(4), map);
        if (p) p = mo::prepare(clip, map, prep, fps);
#else
        std::printf("skipped: built without nlohmann/json, which map= needs\n");
        return 77;
#endif
    } else {
        p = mo::prepare_cmu(clip, prep, fps);
    }
    if (p && opt == "mirror") {
        mo::prepared_clip mirrored;
        p = mo::mirror_prepared(prep, mirrored);
        prep = std::move(mirrored);
    }
    mo::feature_stats stats;
    if (p) p = mo::normalisation_stats({&prep.features}, stats);
    if (!p) {
        std::fprintf(stderr, "%s\n", p.message.c_str());
        return 1;
    }
    std::string text;
    mo::features_to_text(prep.features, &stats, text);
    text += "floor_height 1\n";
    mo::impl::put_number(text, prep.features.floor_height, 17);
    text += "\n";
    const std::string out = argv[2];
    const std::size_t slash = out.find_last_of('/');
    std::FILE* f = std::fopen(out.c_str(), "wb");
    if (!f && slash != std::string::npos) {
        std::fprintf(stderr, "cannot create %s (does %s exist?)\n", out.c_str(), out.substr(0, slash).c_str());
        return 1;
    }
    if (!f || std::fwrite(text.data(), 1, text.size(), f) != text.size() || std::fclose(f) != 0) {
        std::fprintf(stderr, "cannot write %s\n", out.c_str());
        return 1;
    }
    std::printf("%s: %zu frames at %g fps, %zu joints, floor %.4f m -> %s\n", argv[1], prep.features.frames,
                prep.features.fps, prep.features.joint_names.size(), prep.features.floor_height, argv[2]);
    return 0;
}
