// In-betweening evaluation (the authors' src/application.py and src/evaluation.py): SLERP, inertialization and NeMF on
// the shipped model's validation clips (never trained on), 128-frame windows at a stride, gaps 10 / 20 / 30
// and keyframe intervals 5 / 10 / 15 / 20: L2P, L2Q, NPSS (LaFAN1, Harvey et al. 2020), foot skating
// (the authors' src/evaluation.py) and time per solve. JSON and a markdown table out; benchmarks/plot_inbetween.py draws it.
//
//   inbetween_eval --model models/default.nemf --data ../shared/data/mocap/cmu_mb
//                  --clips models/default_train_report.json [--methods slerp,inertialization,nemf,direct,oracle]
//                  [--iters 600]
//                  [--no-warm-start] [--oracle-iters N]
//                  [--stride 64] [--max-windows N] [--gaps 10,20,30] [--every 5,10,15,20]
//                  [--w-rot 1 --w-pos 10 --w-orient 1 --w-trans 1 --w-prior 0 --lr 0.1] [--mirror-average]
//                  [--time-shifts N] [--shift-frames S] [--slerp-blend W] [--json out.json] [--markdown out.md]
//
// L2P normalisation: per joint coordinate std of the canonicalised world positions (LaFAN1's centring and
// facing, see tools/motion/inbetween_tool.hpp) over the TRAINING clips' 128-frame windows (stride 64),
// one set of statistics per setting (its reference frame). Nothing here is a test; no time is asserted.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "bench_common.hpp"
#include "motion/bvh.hpp"
#include "motion/inbetween_tool.hpp"
#include "motion/skeleton_map_json.hpp"
#include "motion/motion_prep.hpp"
#include "nemf/nemf.hpp"

using namespace nemf::motion;

namespace {

struct clip_data {
    std::string name;
    prepared_clip prep;
};

bool load_clip(const std::string& path, const skeleton_map& map, double fps, clip_data& out, std::string& error) {
    bvh_clip c;
    const bvh_result br = read_bvh_file(path, c);
    if (!br) {
        error = path + ": " + br.message;
        return false;
    }
    const prep_result pr = prepare(c, map, out.prep, fps);
    if (!pr) {
        error = path + ": " + pr.message;
        return false;
    }
    return true;
}

struct setting {
    bool gap = true;
    unsigned value = 0;
    std::string label() const { return (gap ? "gap " : "every ") + std::to_string(value); }
};

}  // namespace

int main(int argc, char** argv) {
    std::string model_path = "models/default.nemf", data = "../shared/data/mocap/cmu_mb",
                clips_json = "models/default_train_report.json", json_out, md_out;
    std::vector<std::string> methods = {"slerp", "inertialization"};
    unsigned iters = 600, stride = 64, max_windows = 0, oracle_iters = 0;
    std::vector<unsigned> gaps = {10, 20, 30}, intervals = {5, 10, 15, 20};
    nemf::energy_weights weights;
    float learning_rate = 0.1f, slerp_blend = 0.0f;
    bool mirror_average = false, no_warm_start = false;
    unsigned time_shifts = 1, shift_frames = 16;
    CLI::App app{"In-betweening evaluation on the validation clips (see the top of benchmarks/inbetween_eval.cpp)"};
    app.add_option("--model", model_path, "model blob");
    app.add_option("--data", data, "folder of the model's BVH clips (the names in --clips are relative to it)");
    app.add_option("--clips", clips_json, "training report naming validation_clips and train_clips");
    app.add_option("--methods", methods,
                   "slerp, inertialization, nemf, direct (needs LENM / GENM), oracle (the plain encoders' z of the whole "
                   "true window, no iteration: a reference); each may end in +lock")->delimiter(',');
    app.add_flag("--no-warm-start", no_warm_start,
                 "nemf: start from the plain encoders even when the model has LENM / GENM (default: from their z)");
    app.add_option("--iters", iters, "solver iterations (nemf)")->check(CLI::Range(0u, 1000000u));
    app.add_option("--stride", stride, "window stride in frames")->check(CLI::Range(1u, 100000u));
    app.add_option("--oracle-iters", oracle_iters,
                   "oracle: first refine its z by this many solver iterations on the whole true window (default 0)")
        ->check(CLI::Range(0u, 1000000u));
    app.add_option("--max-windows", max_windows, "at most this many windows per clip (0: all)");
    app.add_option("--gaps", gaps, "gap lengths")->delimiter(',');
    app.add_option("--every", intervals, "keyframe intervals")->delimiter(',');
    app.add_option("--w-rot", weights.rotation, "energy weight of the joint rotations")->check(CLI::NonNegativeNumber);
    app.add_option("--w-pos", weights.position, "energy weight of the positions")->check(CLI::NonNegativeNumber);
    app.add_option("--w-orient", weights.orientation, "energy weight of the root orientation")->check(CLI::NonNegativeNumber);
    app.add_option("--w-trans", weights.translation, "energy weight of the root translation")->check(CLI::NonNegativeNumber);
    app.add_option("--w-prior", weights.prior, "energy weight of the prior 0.5 |z|^2 / n")->check(CLI::NonNegativeNumber);
    app.add_option("--lr", learning_rate, "Adam learning rate")->check(CLI::PositiveNumber);
    app.add_option("--slerp-blend", slerp_blend, "nemf: weight of SLERP mixed into the hidden frames")->check(CLI::Range(0.0f, 1.0f));
    app.add_flag("--mirror-average", mirror_average, "nemf: also in-between the mirror image and average it in");
    app.add_option("--time-shifts", time_shifts, "nemf: views shifted in time by 0, +S, -S, ... frames, averaged")->check(CLI::Range(1u, 64u));
    app.add_option("--shift-frames", shift_frames, "nemf: the shift S of --time-shifts")->check(CLI::Range(1u, 100000u));
    app.add_option("--json", json_out, "JSON output");
    app.add_option("--markdown", md_out, "markdown table output");
    CLI11_PARSE(app, argc, argv);
    // A method, optionally followed by "+lock" (nemf::lock_feet on the hidden frames afterwards).
    // "oracle": nemf from the plain encoders' z of the whole true window (hidden frames included;
    // inbetween_settings::oracle), the reference of what the decoder reaches from the true motion's z; with
    // --oracle-iters N that z is first refined by N solver iterations on every frame of the true window.
    struct method_choice {
        inbetween_method method;
        bool lock;
        std::string label;
        bool oracle;
    };
    std::vector<method_choice> ms;
    for (const std::string& s : methods) {
        const bool lock = s.size() > 5 && s.compare(s.size() - 5, 5, "+lock") == 0;
        const std::string base = lock ? s.substr(0, s.size() - 5) : s;
        const bool oracle = base == "oracle";
        inbetween_method m = inbetween_method::nemf;
        if (!oracle && !parse_method(base, m)) {
            std::cerr << "inbetween_eval: unknown method '" << s << "'\n";
            return 2;
        }
        const bool nemf = m == inbetween_method::nemf && !oracle, learned = m != inbetween_method::slerp &&
                                                                            m != inbetween_method::inertialization;
        ms.push_back({m, lock, (oracle ? (oracle_iters ? "oracle refined " + std::to_string(oracle_iters) : std::string("oracle"))
                                  : std::string(method_name(m))) + (learned && mirror_average ? " mirror-average" : "") +
                                   (learned && time_shifts > 1 ? " time-shifts " + std::to_string(time_shifts) + "x" + std::to_string(shift_frames) : "") +
                                   (learned && slerp_blend > 0.0f ? " slerp-blend " + std::to_string(slerp_blend).substr(0, 4) : "") +
                                   (nemf && no_warm_start ? " no-warm-start" : "") +
                                   (lock ? "+lock" : ""), oracle});
    }
    if (stride == 0) {
        std::cerr << "inbetween_eval: --stride must be positive\n";
        return 2;
    }

    // Model.
    bench::loaded_model lm;  // prints why when the file is missing or invalid
    if (!lm.load(model_path.c_str())) {
        std::cerr << "inbetween_eval: cannot load " << model_path << "\n";
        return 1;
    }
    const nemf::model& model = lm.m;
    skeleton_map map;  // the model's (SMAP, or CMU for older blobs)
    const prep_result mr = model_skeleton_map(model, map);
    if (!mr) {
        std::cerr << "inbetween_eval: " << mr.message << "\n";
        return 1;
    }
    const double fps = double(model.arch().fps);
    const std::uint32_t W = model.arch().clip_length;

    // Clip lists.
    std::ifstream cj(clips_json);
    const nlohmann::json report = nlohmann::json::parse(cj, nullptr, false);
    if (report.is_discarded() || !report.contains("validation_clips") || !report.contains("train_clips")) {
        std::cerr << "inbetween_eval: " << clips_json << " lacks validation_clips / train_clips\n";
        return 1;
    }
    auto load_list = [&](const nlohmann::json& names, std::vector<clip_data>& out, std::vector<std::string>& skipped) {
        for (const auto& n : names) {
            const std::string name = n.get<std::string>();
            clip_data c;
            c.name = name;
            std::string error;
            if (!load_clip(data + "/" + name + ".bvh", map, fps, c, error)) {
                std::cerr << "inbetween_eval: " << error << "\n";
                return false;
            }
            if (c.prep.features.frames < W) {
                skipped.push_back(name);
                continue;
            }
            out.push_back(std::move(c));
        }
        return true;
    };
    std::vector<clip_data> val, train;
    std::vector<std::string> val_skipped, train_skipped;
    if (!load_list(report["validation_clips"], val, val_skipped) || !load_list(report["train_clips"], train, train_skipped))
        return 1;
    std::vector<motion_window> train_windows;
    for (const clip_data& c : train)
        for (long long s0 : evaluation_window_starts(c.prep.features.frames, W, 64)) {
            train_windows.emplace_back();
            cut_window(c.prep, s0, W, train_windows.back());
        }
    std::vector<const motion_window*> train_ptrs;
    for (const motion_window& w : train_windows) train_ptrs.push_back(&w);
    struct val_window {
        const clip_data* clip;
        motion_window w;
    };
    std::vector<val_window> windows;
    for (const clip_data& c : val)
        for (long long s0 : evaluation_window_starts(c.prep.features.frames, W, stride)) {
            val_window v;
            v.clip = &c;
            cut_window(c.prep, s0, W, v.w);
            windows.push_back(std::move(v));
        }
    if (max_windows && windows.size() > max_windows) windows.resize(max_windows);
    std::printf("validation: %zu clips, %zu windows of %u frames (stride %u); %zu clips shorter than a window skipped\n",
                val.size(), windows.size(), W, stride, val_skipped.size());
    std::printf("L2P statistics: %zu training windows from %zu clips\n", train_windows.size(), train.size());

    std::vector<setting> settings;
    for (unsigned g : gaps) settings.push_back({true, g});
    for (unsigned k : intervals) settings.push_back({false, k});

    nlohmann::json out;
    out["model"] = model_path;
    out["window_frames"] = W;
    out["stride"] = stride;
    out["iterations"] = iters;
    out["mirror_average"] = mirror_average;
    out["slerp_blend"] = slerp_blend;
    out["time_shift_views"] = time_shifts;
    out["time_shift_frames"] = shift_frames;
    out["solver"] = {{"w_rot", weights.rotation}, {"w_pos", weights.position}, {"w_orient", weights.orientation}, {"w_trans", weights.translation}, {"w_prior", weights.prior}, {"learning_rate", learning_rate}};
    out["validation_clips"] = report["validation_clips"];
    out["validation_clips_skipped"] = val_skipped;
    out["windows"] = windows.size();
    out["train_windows_for_statistics"] = train_windows.size();
    out["normalisation"] =
        "L2P: world positions canonicalised per window as LaFAN1 (root mean horizontal position to 0, root facing at the "
        "reference frame turned to +z; reference frame = last observed frame before the first hidden one), each joint "
        "coordinate divided by its std over the training clips' 128-frame windows (stride 64) canonicalised the same way";
    out["definitions"] = "tools/motion/inbetween_tool.hpp (inbetween_metrics_of); L2P/L2Q mean over windows of the mean over "
                         "hidden frames; NPSS power-weighted over all windows and channels (LaFAN1's batch); foot skating "
                         "foot skating as the authors' src/evaluation.py (y up) on hidden frames for gaps and all frames for keyframes, mean over windows";
    nlohmann::json rows = nlohmann::json::array();
    std::string md = "| setting | method | L2P | L2Q | NPSS | foot skating cm (GT) | ms per solve (median) |\n"
                     "|---|---|---|---|---|---|---|\n";
    for (const setting& st : settings) {
        std::vector<std::uint8_t> observed(W);
        const nemf::result r = st.gap ? nemf::gap_mask(W, st.value, observed.data()) : nemf::keyframe_mask(W, st.value, observed.data());
        if (!r) {
            std::cerr << "inbetween_eval: " << st.label() << ": " << r.message << "\n";
            return 2;
        }
        position_normaliser norm;
        prep_result pr = normaliser_from_windows(train_ptrs, reference_frame(observed), norm);
        if (!pr) {
            std::cerr << "inbetween_eval: " << pr.message << "\n";
            return 1;
        }
        for (const method_choice& mc : ms) {
            const inbetween_method m = mc.method;
            inbetween_settings is;
            is.method = m;
            is.lock_feet = mc.lock;
            is.solver.max_iterations = iters;
            is.solver.weights = weights;
            is.solver.learning_rate = learning_rate;
            is.slerp_blend = slerp_blend;
            is.mirror_average = mirror_average;
            is.time_shift_views = time_shifts;
            is.time_shift_frames = shift_frames;
            is.warm_start = !no_warm_start;  // nemf: from the direct z when the model has LENM / GENM
            is.oracle = mc.oracle;
            if (mc.oracle) is.solver.max_iterations = oracle_iters;
            double l2p = 0, l2q = 0, fs = 0, fs_gt = 0, gpe = 0;
            npss_sums npss;
            std::vector<double> times;
            nlohmann::json per = nlohmann::json::array();
            for (const val_window& v : windows) {
                inbetween_outcome res;
                pr = run_inbetween(model, v.clip->prep.poses.skel, v.w, observed, is, res);
                inbetween_metrics met;
                if (pr)
                    pr = inbetween_metrics_of(v.w, res.motion, observed, st.gap, norm, v.clip->prep.poses.skel,
                                              v.clip->prep.features.floor_height, met);
                if (!pr) {
                    std::cerr << "inbetween_eval: " << v.clip->name << " frame " << v.w.first_frame << ", " << st.label()
                              << ", " << mc.label << ": " << pr.message << "\n";
                    return 1;
                }
                l2p += met.l2p, l2q += met.l2q, fs += met.foot_skating_cm, fs_gt += met.foot_skating_gt_cm;
                gpe += met.global_position_cm;
                npss.add(met.npss_parts);
                times.push_back(res.total_ms);
                per.push_back({{"clip", v.clip->name}, {"start_frame", v.w.first_frame}, {"l2p", met.l2p}, {"l2q", met.l2q},
                               {"npss", met.npss}, {"global_position_cm", met.global_position_cm},
                               {"foot_skating_cm", met.foot_skating_cm}, {"ms", res.total_ms},
                               {"solve_iterations", res.report.iterations}, {"best_energy", res.report.best_energy}});
            }
            const double n = double(windows.size());
            nlohmann::json row;
            row["mode"] = st.gap ? "gap" : "every";
            row["value"] = st.value;
            row["method"] = mc.label;
            const bool solved = m == inbetween_method::nemf && !mc.oracle;
            row["iterations"] = solved ? iters : mc.oracle ? oracle_iters : 0;
            row["l2p"] = l2p / n;
            row["l2q"] = l2q / n;
            row["npss"] = npss.value();
            row["global_position_cm"] = gpe / n;
            row["foot_skating_cm"] = fs / n;
            row["foot_skating_gt_cm"] = fs_gt / n;
            row["ms_median"] = bench::summarize(times).median;
            row["ms_mean"] = [&] {
                double s = 0;
                for (double t : times) s += t;
                return times.empty() ? 0.0 : s / double(times.size());
            }();
            row["per_window"] = per;
            rows.push_back(row);
            char line[512];
            std::snprintf(line, sizeof line, "| %s | %s%s | %.3f | %.3f | %.4f | %.3f (%.3f) | %.3f |\n", st.label().c_str(),
                          mc.label.c_str(), solved ? (" " + std::to_string(iters) + " it").c_str() : "",
                          l2p / n, l2q / n, npss.value(), fs / n, fs_gt / n, bench::summarize(times).median);
            md += line;
            std::printf("%s", line);
            std::fflush(stdout);
        }
    }
    out["results"] = rows;
    if (!json_out.empty()) {
        std::ofstream o(json_out);
        o << out.dump(2) << "\n";
        if (!o) {
            std::cerr << "inbetween_eval: cannot write " << json_out << "\n";
            return 1;
        }
    }
    if (!md_out.empty()) {
        std::ofstream o(md_out);
        o << md;
        if (!o) {
            std::cerr << "inbetween_eval: cannot write " << md_out << "\n";
            return 1;
        }
    }
    return 0;
}
