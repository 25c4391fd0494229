// nemf: the command-line tool.
//   nemf info MODEL
//   nemf decode MODEL [--z Z.json] [--fps F] (--frames N | --seconds S) -o OUT.json|OUT.bvh
//   nemf reconstruct MODEL IN.bvh -o OUT.bvh [--fps F] [--stride K] [--refine N] [--mirror-average] [--report R.json]
//   nemf sample MODEL -o OUT.bvh [--seed S] [--fps F] [--seconds S] [--prior auto|standard]
//   nemf interpolate MODEL A.bvh B.bvh -o OUT.bvh [--steps N] [--fps F]
//   nemf inbetween MODEL IN.bvh -o OUT.bvh (--gap N | --every K) [--method nemf|direct|slerp|inertialization]
//                  [--no-warm-start]
//                  [--iters N] [--start SECONDS] [--frames W] [--report R.json] [--lock-feet] [--mirror-average]
//                  [--time-shifts N] [--shift-frames S]
//   nemf renavigate MODEL REF.bvh -o OUT.bvh (--path PATH.json | --line METRES | --circle RADIUS | --sine A,P)
//                   [--frames W] [--start SECONDS] [--iters N] [--method nemf|reroot] [--report R.json]
// Tools may do file I/O and print; the library headers never do.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <random>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "motion/aligned_bytes.hpp"
#include "motion/bvh.hpp"
#include "motion/inbetween_tool.hpp"
#include "motion/motion_prep.hpp"
#include "motion/reconstruct.hpp"
#include "motion/renavigate_tool.hpp"
#include "motion/skeleton_map_json.hpp"
#include "nemf/nemf.hpp"

namespace {

// A whole file in 64-aligned memory (the blob is used in place from here).
using blob_file = nemf::motion::aligned_bytes;

bool read_blob(const std::string& path, blob_file& out, std::string& error) {
    std::ifstream in(path, std::ios::binary | std::ios::ate);
    if (!in) {
        error = "cannot open '" + path + "'";
        return false;
    }
    const std::streamoff n = in.tellg();
    if (n < 0) {
        error = "cannot read '" + path + "'";
        return false;
    }
    out.resize(static_cast<std::size_t>(n));
    in.seekg(0);
    if (!in.read(reinterpret_cast<char*>(out.data), n)) {
        error = "cannot read '" + path + "'";
        return false;
    }
    return true;
}

const char* kind_name(nemf::model_kind k) {
    return k == nemf::model_kind::generative ? "generative (latent-conditioned)" : "single motion";
}

const char* meaning_name(nemf::channel_meaning m) {
    switch (m) {
        case nemf::channel_meaning::unused: return "unused";
        case nemf::channel_meaning::joint_rotations_6d: return "joint rotations (root frame, rows-6D)";
        case nemf::channel_meaning::root_orientation_6d: return "root orientation (world, rows-6D)";
        case nemf::channel_meaning::root_velocity: return "root velocity (world, m/s)";
        case nemf::channel_meaning::root_height: return "root height (m)";
        case nemf::channel_meaning::contact_logits: return "contact logits";
    }
    return "?";
}

const char* input_name(nemf::layer_input i) {
    switch (i) {
        case nemf::layer_input::h: return "h";
        case nemf::layer_input::pe: return "PE";
        case nemf::layer_input::z_l: return "z_l";
        case nemf::layer_input::z_g: return "z_g";
        default: return "?";
    }
}

// Groups numbers with commas: 23151766 -> "23,151,766".
std::string grouped(std::uint64_t v) {
    std::string s = std::to_string(v);
    for (int i = static_cast<int>(s.size()) - 3; i > 0; i -= 3) s.insert(static_cast<std::size_t>(i), ",");
    return s;
}

// Reads and validates a model; on failure prints "nemf CMD: ..." and returns false.
bool open_model(const char* cmd, const std::string& path, blob_file& f, nemf::model& m) {
    std::string error;
    if (!read_blob(path, f, error)) {
        std::cerr << "nemf " << cmd << ": " << error << "\n";
        return false;
    }
    const nemf::result r = nemf::model::create(f.data, f.size, m);
    if (!r) {
        std::cerr << "nemf " << cmd << ": '" << path << "' is not a valid model: " << nemf::status_name(r.code) << ": "
                  << r.message << "\n";
        return false;
    }
    return true;
}

int run_info(const std::string& path) {
    blob_file f;
    nemf::model m;
    if (!open_model("info", path, f, m)) return 1;
    const nemf::architecture& a = m.arch();
    std::printf("model          %s\n", path.c_str());
    std::printf("format         nemf blob version %u, %s bytes\n", m.format(), grouped(m.size_bytes()).c_str());
    std::printf("checksum       0x%08x (CRC-32, verified ok)\n", m.stored_checksum());
    std::printf("kind           %s\n", kind_name(a.kind));
    std::printf("parameters     %s\n", grouped(m.parameter_count()).c_str());
    std::printf("tensors        %u; weight matrices %s%s\n", m.tensor_count(),
                m.mixed_weight_precision() ? "in mixed precisions" : nemf::dtype_name(m.weight_precision()),
                m.has_fixed_point() ? ", with the integer-only decoder (FXPT)" : "");
    std::printf("hidden         %u\n", a.hidden);
    std::printf("layers         %u (local head after layer %u", a.num_layers, a.local_head_layer);
    if (a.has_global_head()) std::printf(", global head after layer %u", a.global_head_layer);
    std::printf(")\n");
    std::printf("PE bandwidth   %u (width %u)\n", a.pe_bandwidth, a.pe_width());
    std::printf("latents        z_l %u, z_g %u", a.z_l_size, a.z_g_size);
    if (m.has_prior())
        std::printf("; PRIO prior (Gaussian, rank %u; nemf sample draws from it)", m.prior().rank);
    std::printf("\n");
    std::printf("heads          local %u, global %u\n", a.local_out, a.global_out);
    std::printf("clip           %u frames at %g fps (t = 2k/%u - 1)\n", a.clip_length, double(a.fps), a.clip_length);
    std::printf("joints         %u, root transform %s\n", a.num_joints, a.root_transform ? "on (joint 0 := I)" : "off");
    for (std::uint32_t i = 0; i < a.num_layers; ++i) {
        const nemf::layer_info& l = a.layers[i];
        std::printf("  layer %-2u     [", i);
        for (std::uint32_t k = 0; k < l.num_inputs; ++k) std::printf("%s%s", k ? ", " : "", input_name(l.inputs[k]));
        std::printf("] %u -> %u%s%s%s\n", l.in_features, a.hidden, l.layer_norm ? ", LayerNorm" : "", l.relu ? ", ReLU" : "",
                    l.latent_apart ? ", latent columns apart" : "");
    }
    for (std::uint32_t i = 0; i < a.num_segments; ++i) {
        const nemf::segment_info& s = a.segments[i];
        std::printf("  %s[%u:%u]  %s\n", s.head == nemf::head_id::local ? "local" : "global", s.first,
                    s.first + s.count, meaning_name(s.meaning));
    }
    for (std::uint32_t i = 0; i < a.num_joint_copies; ++i)
        std::printf("  copy         joint %u := joint %u\n", a.joint_copies[i].dst, a.joint_copies[i].src);
    for (nemf::encoder_id id : {nemf::encoder_id::local, nemf::encoder_id::global}) {
        const nemf::encoder_program& e = m.encoder(id);
        const char* which = id == nemf::encoder_id::local ? "local encoder " : "global encoder";
        if (e.present)
            std::printf("%s %u frames x %u features -> %u (%u ops%s)\n", which, e.input_frames, e.input_channels,
                        e.output_size, e.num_ops, e.input_mean ? ", input standardised" : "");
        else
            std::printf("%s none\n", which);
    }
    // The in-betweening encoders (weights_format.md section 13), only when present.
    for (nemf::encoder_id id : {nemf::encoder_id::inbetween_local, nemf::encoder_id::inbetween_global}) {
        const nemf::encoder_program& e = m.encoder(id);
        if (e.present)
            std::printf("%s %u frames x %u features (the last: observed mask) -> %u (%u ops)\n",
                        id == nemf::encoder_id::inbetween_local ? "in-betweening local encoder (LENM) "
                                                                : "in-betweening global encoder (GENM)",
                        e.input_frames, e.input_channels, e.output_size, e.num_ops);
    }
    if (m.has_skeleton()) {
        const nemf::skeleton_view& s = m.skeleton();
        std::printf("skeleton       %u joints, up axis %c, root '%s'\n", s.num_joints, "xyz"[s.up_axis], s.joint_name(0));
    } else {
        std::printf("skeleton       none (no positions)\n");
    }
    return 0;
}

bool read_latent(const std::string& path, const char* key, std::uint32_t size, const nlohmann::json& j,
                 std::vector<float>& out, std::string& error) {
    out.assign(size, 0.0f);
    if (!j.contains(key)) return true;  // absent: zeros
    const nlohmann::json& v = j[key];
    if (!v.is_array()) {
        error = std::string("'") + key + "' in " + path + " is not an array";
        return false;
    }
    if (v.size() != size) {
        error = std::string("'") + key + "' in " + path + " has " + std::to_string(v.size()) + " values, the model needs " +
                std::to_string(size);
        return false;
    }
    for (std::size_t i = 0; i < size; ++i) {
        if (!v[i].is_number()) {
            error = std::string("'") + key + "'[" + std::to_string(i) + "] in " + path + " is not a number";
            return false;
        }
        out[i] = v[i].get<float>();
    }
    return true;
}

struct decode_args {
    std::string model, z, output;
    double fps = 0.0;
    long long frames = -1;
    double seconds = -1.0;
};

bool write_clip(const char* cmd, const nemf::motion::bvh_clip& c, const std::string& path);
bool write_latent_bvh(const char* cmd, const nemf::model& m, const nemf::motion::reconstruction& rec, nemf::motion::bvh_clip& out);

int run_decode(const decode_args& args) {
    blob_file f;
    nemf::model m;
    if (!open_model("decode", args.model, f, m)) return 1;
    std::string error;
    const nemf::architecture& a = m.arch();
    const double fps = args.fps > 0.0 ? args.fps : double(a.fps);
    if (!(std::isfinite(fps) && fps > 0.0)) {
        std::cerr << "nemf decode: --fps must be a positive number\n";
        return 2;
    }
    long long frames = args.frames;
    if (args.seconds >= 0.0) {
        if (!std::isfinite(args.seconds)) {
            std::cerr << "nemf decode: --seconds must be finite\n";
            return 2;
        }
        frames = static_cast<long long>(std::floor(args.seconds * fps + 1e-9));  // frames at 0, 1/F, ... < S
    }
    if (frames < 1 || frames > 10000000) {
        std::cerr << "nemf decode: the number of frames must be between 1 and 10,000,000\n";
        return 2;
    }

    nlohmann::json zj = nlohmann::json::object();
    if (!args.z.empty()) {
        std::ifstream zin(args.z);
        if (!zin) {
            std::cerr << "nemf decode: cannot open '" << args.z << "'\n";
            return 1;
        }
        zj = nlohmann::json::parse(zin, nullptr, false);
        if (zj.is_discarded() || !zj.is_object()) {
            std::cerr << "nemf decode: '" << args.z << "' is not a JSON object {\"z_l\": [...], \"z_g\": [...]}\n";
            return 1;
        }
    }
    std::vector<float> z_l, z_g;
    if (!read_latent(args.z, "z_l", a.z_l_size, zj, z_l, error) || !read_latent(args.z, "z_g", a.z_g_size, zj, z_g, error)) {
        std::cerr << "nemf decode: " << error << "\n";
        return 1;
    }

    const std::string& out_path = args.output;
    if (out_path.size() > 4 && out_path.compare(out_path.size() - 4, 4, ".bvh") == 0) {
        // BVH of the model's skeleton: frames i / F, the root path from "origin" (metres; nemf encode writes
        // the window's first root position) or from (0, 0, 0) (decode_latent).
        using namespace nemf::motion;
        double origin[3] = {0, 0, 0};
        if (zj.contains("origin")) {
            const nlohmann::json& o = zj["origin"];
            bool ok = o.is_array() && o.size() == 3;
            for (std::size_t k = 0; ok && k < 3; ++k) {
                ok = o[k].is_number() && std::isfinite(o[k].get<double>());
                if (ok) origin[k] = o[k].get<double>();
            }
            if (!ok) {
                std::cerr << "nemf decode: '" << args.z << "': \"origin\" must be three finite numbers (metres)\n";
                return 1;
            }
        }
        reconstruction rec;
        const prep_result pr = decode_latent(m, z_l, z_g, fps, static_cast<std::size_t>(frames), origin, rec);
        if (!pr) {
            std::cerr << "nemf decode: " << pr.message << "\n";
            return 1;
        }
        bvh_clip bvh;
        if (!write_latent_bvh("decode", m, rec, bvh) || !write_clip("decode", bvh, out_path)) return 1;
        std::printf("decoded %lld frames at %g fps into %s (BVH, %u joints: the training skeleton's names, offsets and unit); decode %.4f ms per frame\n", frames, fps,
                    out_path.c_str(), a.num_joints, rec.decode_ms_total / double(frames));
        return 0;
    }
    std::vector<float> binding(nemf::binding_size_bytes(m) / sizeof(float));
    nemf::latent_binding b;
    const nemf::result rb = nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), binding.data(),
                                       binding.size() * sizeof(float), b);
    if (!rb) {
        std::cerr << "nemf decode: " << rb.message << "\n";
        return 1;
    }
    std::vector<unsigned char> workspace(nemf::workspace_size_bytes(m));
    const std::uint32_t J = a.num_joints;
    std::vector<float> local(a.local_out), global(a.global_out);
    std::vector<glm::mat3> joint_rot(J);
    std::vector<glm::quat> local_q(J);
    std::vector<glm::vec3> pos(J);
    glm::mat3 root(1.0f);
    const bool skeleton = m.has_skeleton();
    const bool has_root = a.find_segment(nemf::channel_meaning::root_orientation_6d) != nullptr;

    nlohmann::json out;
    out["model"] = args.model;
    out["fps"] = fps;
    out["model_fps"] = a.fps;
    out["clip_length"] = a.clip_length;
    out["quaternion_order"] = "wxyz";
    // With a skeleton, rotations are parent-relative (local); without one, root-frame global.
    out["rotation_space"] = skeleton ? "local" : "root_frame_global";
    if (skeleton) {
        nlohmann::json names = nlohmann::json::array();
        for (std::uint32_t j = 0; j < J; ++j) names.push_back(m.skeleton().joint_name(j));
        out["joint_names"] = names;
    }
    nlohmann::json ts = nlohmann::json::array(), locals = nlohmann::json::array(), globals = nlohmann::json::array(),
                   rotations = nlohmann::json::array(), positions = nlohmann::json::array(), roots = nlohmann::json::array();
    for (long long i = 0; i < frames; ++i) {
        const float t = nemf::seconds_to_t(m, double(i) / fps);
        nemf::frame_outputs fo;
        fo.local_head = local.data();
        fo.global_head = a.has_global_head() ? global.data() : nullptr;
        fo.joint_rotations = joint_rot.data();
        if (skeleton) {
            fo.local_quaternions = local_q.data();
            fo.positions = pos.data();
        }
        if (has_root) fo.root_orientation = &root;
        const nemf::status s = nemf::decode_frame(b, t, workspace.data(), workspace.size(), fo);
        if (s != nemf::status::ok) {
            std::cerr << "nemf decode: frame " << i << " failed: " << nemf::status_name(s) << "\n";
            return 1;
        }
        ts.push_back(t);
        locals.push_back(local);
        globals.push_back(global);
        nlohmann::json frame_rot = nlohmann::json::array(), frame_pos = nlohmann::json::array();
        for (std::uint32_t j = 0; j < J; ++j) {
            const glm::quat q = skeleton ? local_q[j] : nemf::matrix_to_quat(joint_rot[j]);
            frame_rot.push_back({q.w, q.x, q.y, q.z});
            if (skeleton) frame_pos.push_back({pos[j].x, pos[j].y, pos[j].z});
        }
        rotations.push_back(frame_rot);
        if (skeleton) positions.push_back(frame_pos);
        if (has_root) {
            const glm::quat q = nemf::matrix_to_quat(root);
            roots.push_back({q.w, q.x, q.y, q.z});
        }
    }
    out["t"] = ts;
    out["local"] = locals;
    out["global"] = globals;
    out["rotations"] = rotations;
    if (skeleton) out["positions"] = positions;
    if (has_root) out["root_orientation"] = roots;

    std::ofstream o(args.output);
    if (!o) {
        std::cerr << "nemf decode: cannot write '" << args.output << "'\n";
        return 1;
    }
    o << out.dump() << "\n";
    if (!o) {
        std::cerr << "nemf decode: write to '" << args.output << "' failed\n";
        return 1;
    }
    std::printf("decoded %lld frames at %g fps (t from %g to %g) into %s\n", frames, fps, double(ts.front().get<float>()),
                double(ts.back().get<float>()), args.output.c_str());
    return 0;
}

// ---------------------------------------------------------------------------------------------
// reconstruct / sample / interpolate (tools/motion/reconstruct.hpp does the work).

// A model that reconstruct / sample / interpolate can use (open_model plus the capabilities they need).
bool load_model(const char* cmd, const std::string& path, blob_file& f, nemf::model& m) {
    if (!open_model(cmd, path, f, m)) return false;
    if (!m.has_skeleton() || !m.encoder(nemf::encoder_id::local).present || !m.encoder(nemf::encoder_id::global).present ||
        !m.arch().find_segment(nemf::channel_meaning::root_velocity)) {
        std::cerr << "nemf " << cmd << ": '" << path
                  << "' needs a skeleton, both encoders and root velocity/height outputs (a model from nemf_tools.train)\n";
        return false;
    }
    return true;
}

// How a command reads its BVH input: --first-frame and --skeleton-map (the same flags everywhere).
struct clip_options {
    std::string first_frame = "auto";
    std::string skeleton_map;  // empty: the model's own map (SMAP, or CMU for older blobs)
};

void add_clip_options(CLI::App* c, clip_options& o) {
    c->add_option("--first-frame", o.first_frame,
                  "frame 0 of the BVH: auto (default: dropped only when it is a rest pose unlike frame 1, as the CMU "
                  "T-pose), motion (kept) or rest (dropped)");
    c->add_option("--skeleton-map", o.skeleton_map,
                  "JSON map of your BVH's joint names, unit and up axis onto the model's joints (default: the model's "
                  "own map; weights_format.md section 11)");
}

bool load_clip(const char* cmd, const std::string& path, const nemf::model& m, const clip_options& co,
               nemf::motion::bvh_clip& clip, nemf::motion::prepared_clip& prep, nemf::motion::skeleton_map& map) {
    using namespace nemf::motion;
    first_frame ff;
    if (!parse_first_frame(co.first_frame, ff)) {
        std::cerr << "nemf " << cmd << ": --first-frame must be auto, motion or rest (got '" << co.first_frame << "')\n";
        return false;
    }
    prep_result mr = co.skeleton_map.empty() ? model_skeleton_map(m, map) : user_skeleton_map(m, co.skeleton_map, map);
    if (!mr) {
        std::cerr << "nemf " << cmd << ": " << mr.message << "\n";
        return false;
    }
    const bvh_result br = read_bvh_file(path, clip);
    if (!br) {
        // read_bvh_file's messages name the file where the failure is not on a line; lines get it here
        std::cerr << "nemf " << cmd << ": " << (br.message.find(path) == std::string::npos ? path + ": " : std::string())
                  << br.message << "\n";
        return false;
    }
    const prep_result pr = prepare(clip, map, prep, double(m.arch().fps), ff);
    if (!pr) {
        std::cerr << "nemf " << cmd << ": " << path << ": cannot prepare it with the skeleton map '" << map.name
                  << "': " << pr.message << "\n";
        return false;
    }
    return true;
}

bool write_clip(const char* cmd, const nemf::motion::bvh_clip& c, const std::string& path) {
    const nemf::motion::bvh_result wr = nemf::motion::write_bvh_file(c, path);
    if (!wr) {
        std::cerr << "nemf " << cmd << ": cannot write '" << path << "': " << wr.message << "\n";
        return false;
    }
    return true;
}

double median(std::vector<double> v) {
    if (v.empty()) return 0.0;
    std::sort(v.begin(), v.end());
    const std::size_t n = v.size();
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

struct reconstruct_args {
    std::string model, input, output, report;
    double fps = 0.0;
    unsigned stride = 64;
    unsigned refine = 0;  // latent optimisation iterations after encoding (the authors' motion reconstruction, src/application.py)
    bool mirror_average = false;  // also decode the mirror image and average (reconstruct_options)
    clip_options clip;
};

int run_reconstruct(const reconstruct_args& args) {
    using namespace nemf::motion;
    blob_file f;
    nemf::model m;
    if (!load_model("reconstruct", args.model, f, m)) return 1;
    bvh_clip clip;
    prepared_clip prep;
    skeleton_map map;
    if (!load_clip("reconstruct", args.input, m, args.clip, clip, prep, map)) return 1;
    const double model_fps = double(m.arch().fps);
    const double fps = args.fps > 0.0 ? args.fps : model_fps;
    if (!std::isfinite(fps) || fps > 10000.0) {
        std::cerr << "nemf reconstruct: --fps must be a positive number up to 10000\n";
        return 2;
    }
    const std::uint32_t W = m.encoder(nemf::encoder_id::local).input_frames;
    if (args.stride < 1 || args.stride > W / 2) {  // windows overlap by at least half, so every seam blends
        std::cerr << "nemf reconstruct: --stride must be between 1 and " << W / 2 << "\n";
        return 2;
    }
    const double duration = duration_seconds(clip, prep.dropped_first_frame);
    reconstruct_options opt;
    opt.fps = fps;
    opt.stride = args.stride;
    opt.refine_iterations = args.refine;
    opt.mirror_average = args.mirror_average;
    reconstruction rec;
    prep_result r = reconstruct(m, prep, duration, opt, rec);
    if (!r) {
        std::cerr << "nemf reconstruct: " << r.message << "\n";
        return 1;
    }
    bvh_clip out;
    r = reconstruction_to_bvh(clip, map.source, rec, map.unit_to_metres, out);
    if (!r) {
        std::cerr << "nemf reconstruct: " << r.message << "\n";
        return 1;
    }
    if (!write_clip("reconstruct", out, args.output)) return 1;
    if (rec.padded_frames)
        std::printf("note: the clip has %zu frames at %g fps, shorter than one %u-frame window: padded by repeating its "
                    "last frame %zu times\n",
                    prep.features.frames, model_fps, W, rec.padded_frames);
    std::printf("reconstructed %s (%.3f s, %zu windows) into %s: %zu frames at %g fps\n", args.input.c_str(), duration,
                rec.window_starts.size(), args.output.c_str(), rec.frames, fps);
    std::printf("decode: %.4f ms per frame (median over windows), %.1f ms total for %zu decoded frames\n",
                median(rec.decode_ms_per_frame), rec.decode_ms_total, rec.frames_decoded);

    if (!args.report.empty()) {
        reconstruction at_model = rec;
        if (std::fabs(fps - model_fps) > 1e-9) {
            reconstruct_options o2 = opt;
            o2.fps = model_fps;
            r = reconstruct(m, prep, duration, o2, at_model);
            if (!r) {
                std::cerr << "nemf reconstruct: " << r.message << "\n";
                return 1;
            }
        }
        recon_metrics met;
        r = reconstruction_metrics(prep, at_model, met);
        if (!r) {
            std::cerr << "nemf reconstruct: metrics: " << r.message << "\n";
            return 1;
        }
        nlohmann::json j;
        j["model"] = args.model;
        j["input"] = args.input;
        j["output"] = args.output;
        j["fps"] = fps;
        j["model_fps"] = model_fps;
        j["duration_s"] = duration;
        j["frames"] = rec.frames;
        j["input_frames_model_fps"] = prep.features.frames;
        j["window_frames"] = W;
        j["window_stride"] = args.stride;
        j["refine_iterations"] = args.refine;
        j["mirror_average"] = args.mirror_average;  // true: every output frame was decoded twice
        j["window_starts"] = rec.window_starts;
        j["padded_frames"] = rec.padded_frames;
        nlohmann::json d;
        d["per_frame_ms"] = {{"median", median(rec.decode_ms_per_frame)},
                             {"max", rec.decode_ms_per_frame.empty()
                                         ? 0.0
                                         : *std::max_element(rec.decode_ms_per_frame.begin(), rec.decode_ms_per_frame.end())}};
        d["total_ms"] = rec.decode_ms_total;
        d["frames_decoded"] = rec.frames_decoded;
        d["definition"] = "nemf::decode_job (batched, one thread) per window: wall time / frames decoded in that window; "
                          "median and max over the windows; overlapping windows decode the overlap twice";
        j["decode"] = d;
        nlohmann::json e;
        e["frames"] = met.frames;
        e["fps"] = model_fps;
        e["mpe_cm"] = met.mpe_cm;
        e["mpe_own_skeleton_cm"] = met.mpe_own_skeleton_cm;
        e["mre_deg"] = met.mre_deg;
        e["moe_deg"] = met.moe_deg;
        e["mte_cm"] = met.mte_cm;
        e["fde_cm"] = met.fde_cm;
        nlohmann::json pj = nlohmann::json::object();
        for (std::size_t k = 0; k < met.mre_per_joint_deg.size(); ++k)
            pj[prep.poses.skel.names[k]] = {{"mpe_cm", met.mpe_per_joint_cm[k]}, {"mre_deg", met.mre_per_joint_deg[k]}};
        e["per_joint"] = pj;
        e["definition"] = "the paper's reconstruction metrics (the authors' src/evaluation.py) against the input prepared by prepare() with the model's skeleton map, on the model's frames: MPE mean |pos - gt| "
                          "of root-relative, orientation-free FK positions (all joints), gt = FK of the input's true local "
                          "rotations on the model's skeleton (the authors train on one skeleton); mpe_own_skeleton_cm the same "
                          "with gt = the input's positions on its own captured skeleton; MRE mean geodesic of local rotations "
                          "of joints 1..J-1; MOE geodesic of the world root orientation; MTE mean |root translation - gt| "
                          "(decoded root velocity integrated from the input's first root position); FDE mean over joints of "
                          "the world position error at the last frame; per_joint: MPE and MRE of each joint of the model's skeleton "
                          "(their means are mpe_cm and, over joints 1..J-1, mre_deg)";
        j["errors"] = e;
        nlohmann::json fs;
        fs["reconstruction_cm"] = met.foot_skating_cm;
        fs["input_cm"] = met.foot_skating_input_cm;
        fs["floor_height_m"] = prep.features.floor_height;
        std::string feet_names;
        {
            std::vector<int> feet;
            if (nemf::motion::skating_feet(prep.poses.skel, feet))
                for (int k : feet) feet_names += (feet_names.empty() ? "" : ", ") + prep.poses.skel.names[static_cast<std::size_t>(k)];
        }
        fs["definition"] = "foot skating as the authors' src/evaluation.py, with y up: feet (the skeleton map's ankles and toes) " + feet_names + "; v = horizontal (x, z) "
                           "norm of estimate_linear_velocity(world position) * dt; h = y - floor (the input's 5th-percentile "
                           "toe height); contact h < 0.08 m (ankles) / 0.04 m (toes); s = v * (2 - 2^clamp(h/thr, 0, 1)) * "
                           "100 cm on contact, 0 elsewhere; mean over frames x feet; the mask in the feet's own order";
        j["foot_skating"] = fs;
        std::ofstream o(args.report);
        if (!o) {
            std::cerr << "nemf reconstruct: cannot write '" << args.report << "'\n";
            return 1;
        }
        o << j.dump(2) << "\n";
        std::printf("errors (%zu frames at %g fps): MPE %.2f cm (own skeleton %.2f cm), MRE %.2f deg, MOE %.2f deg, MTE "
                    "%.2f cm, FDE %.2f cm, foot skating %.3f cm (input %.3f cm); report %s\n",
                    met.frames, model_fps, met.mpe_cm, met.mpe_own_skeleton_cm, met.mre_deg, met.moe_deg, met.mte_cm, met.fde_cm, met.foot_skating_cm,
                    met.foot_skating_input_cm, args.report.c_str());
    }
    return 0;
}

// A decoded latent as a BVH of the model's skeleton (metres).
bool write_latent_bvh(const char* cmd, const nemf::model& m, const nemf::motion::reconstruction& rec, nemf::motion::bvh_clip& out) {
    using namespace nemf::motion;
    // The model's map (SMAP, or CMU for older blobs with its joints); without one: SKEL's names, metres.
    skeleton_map map;
    if (!model_skeleton_map(m, map)) {
        if (m.has_skeleton_map()) {
            const prep_result mr = model_skeleton_map(m, map);
            std::cerr << "nemf " << cmd << ": " << mr.message << "\n";
            return false;
        }
        map = skeleton_map();
        for (std::uint32_t j = 0; m.has_skeleton() && j < m.skeleton().num_joints; ++j) map.model.push_back(m.skeleton().joint_name(j));
        map.source = map.model;
    }
    bvh_clip skel;
    std::vector<std::string> names;
    prep_result r = model_skeleton_bvh(m, map, skel, names);
    if (r) r = reconstruction_to_bvh(skel, names, rec, map.unit_to_metres, out);
    if (!r) {
        std::cerr << "nemf " << cmd << ": " << r.message << "\n";
        return false;
    }
    return true;
}

// ---------------------------------------------------------------------------------------------
// encode: the latents of a clip's windows (what reconstruct decodes), as JSON that decode --z reads.

struct encode_args {
    clip_options clip;
    std::string model, input, output;
    double start = 0.0;
    unsigned frames = 0;
    unsigned stride = 64;
};

// Frames [first, first + count) of `f` as features of their own (the same values).
nemf::motion::motion_features slice_features(const nemf::motion::motion_features& f, std::size_t first, std::size_t count) {
    nemf::motion::motion_features out = f;
    out.frames = count;
    for (nemf::motion::feature_array& a : out.arrays) {
        const std::size_t pf = a.per_frame();
        a.data.assign(f.find(a.name)->data.begin() + static_cast<std::ptrdiff_t>(first * pf),
                      f.find(a.name)->data.begin() + static_cast<std::ptrdiff_t>((first + count) * pf));
    }
    return out;
}

int run_encode(const encode_args& args, bool start_given, bool frames_given) {
    using namespace nemf::motion;
    blob_file f;
    nemf::model m;
    if (!load_model("encode", args.model, f, m)) return 1;
    if (!std::isfinite(args.start) || args.start < 0.0) {
        std::cerr << "nemf encode: --start must be a non-negative number of seconds\n";
        return 2;
    }
    const std::uint32_t L = m.encoder(nemf::encoder_id::local).input_frames;
    const std::uint32_t W = frames_given ? args.frames : L;
    if (W < 1 || W > L) {
        std::cerr << "nemf encode: --frames must be between 1 and the encoders' window of " << L << " frames\n";
        return 2;
    }
    if (args.stride < 1 || args.stride > L) {
        std::cerr << "nemf encode: --stride must be between 1 and " << L << "\n";
        return 2;
    }
    bvh_clip clip;
    prepared_clip prep;
    skeleton_map map;
    if (!load_clip("encode", args.input, m, args.clip, clip, prep, map)) return 1;
    const double fps = double(m.arch().fps);
    const std::size_t T = prep.features.frames;
    const feature_array* tr = prep.features.find("trans");
    std::vector<long long> starts;
    motion_features part;
    const motion_features* src = &prep.features;
    if (start_given || frames_given) {  // one window of W frames (shorter than the encoders' window: padded)
        const long long first = std::llround(args.start * fps);
        if (static_cast<unsigned long long>(first) + W > T) {
            std::cerr << "nemf encode: " << args.input << " is too short: it has " << T << " frames at " << fps
                      << " fps; a " << W << "-frame window from --start " << args.start << " s (frame " << first
                      << ") needs " << first + W << "\n";
            return 1;
        }
        part = slice_features(prep.features, static_cast<std::size_t>(first), W);
        src = &part;
        starts.push_back(first);
    } else {
        if (T < L) {
            std::cerr << "nemf encode: " << args.input << " has " << T << " frames at " << fps
                      << " fps, fewer than the encoders' " << L << "-frame window: give --frames N (N <= " << T
                      << ") to encode N frames, padded by repeating the last as nemf reconstruct does\n";
            return 1;
        }
        starts = window_starts(T, L, args.stride);  // reconstruct's windows
    }
    nlohmann::json windows = nlohmann::json::array();
    for (long long s0 : starts) {
        std::vector<float> z_l, z_g;
        // One --start / --frames window: the whole clip's poses, the window cut to its W frames (the
        // velocities at its ends take the clip's neighbouring frames, as the sliced features do).
        const prep_result r = encode_window(m, prep.features, s0, z_l, z_g, src == &part ? static_cast<std::uint32_t>(W) : 0u);
        if (!r) {
            std::cerr << "nemf encode: " << r.message << "\n";
            return 1;
        }
        const std::size_t o = static_cast<std::size_t>(s0) * 3;
        nlohmann::json w;
        w["start_frame"] = s0;
        w["start_seconds"] = double(s0) / fps;
        w["frames"] = src == &part ? W : std::min<std::size_t>(L, T - static_cast<std::size_t>(s0));
        w["origin"] = {tr->data[o], tr->data[o + 1], tr->data[o + 2]};
        w["z_l"] = z_l;
        w["z_g"] = z_g;
        windows.push_back(w);
    }
    nlohmann::json out;
    out["model"] = args.model;
    out["input"] = args.input;
    out["skeleton_map"] = map.name;
    out["fps"] = fps;
    out["window_frames"] = L;
    out["first_frame_dropped"] = prep.dropped_first_frame;
    out["definition"] = "z = the encoders' mean (mu) of each window of the prepared clip (frame 0 after --first-frame, "
                        "at the model's fps); origin: the window's first root position, metres, world frame; the "
                        "top-level z_l / z_g / origin are the first window's, which nemf decode --z reads";
    out["z_l"] = windows[0]["z_l"];
    out["z_g"] = windows[0]["z_g"];
    out["origin"] = windows[0]["origin"];
    out["windows"] = windows;
    std::ofstream o(args.output);
    if (!o || !(o << out.dump(1) << "\n")) {
        std::cerr << "nemf encode: cannot write '" << args.output << "'\n";
        return 1;
    }
    std::printf("encoded %zu window%s of %s (%zu frames at %g fps) into %s\n", starts.size(), starts.size() == 1 ? "" : "s",
                args.input.c_str(), T, fps, args.output.c_str());
    return 0;
}

struct sample_args {
    std::string model, output;
    unsigned long long seed = 0;
    double fps = 0.0, seconds = -1.0;
    std::string prior = "auto";  // auto: the blob's PRIO prior when it has one, else N(0, I); standard: N(0, I)
};

int run_sample(const sample_args& args) {
    using namespace nemf::motion;
    blob_file f;
    nemf::model m;
    if (!load_model("sample", args.model, f, m)) return 1;
    const nemf::architecture& a = m.arch();
    const double fps = args.fps > 0.0 ? args.fps : double(a.fps);
    const double seconds = args.seconds >= 0.0 ? args.seconds : double(a.clip_length) / double(a.fps);
    if (!std::isfinite(fps) || !std::isfinite(seconds) || fps > 10000.0 || seconds > 3600.0) {
        std::cerr << "nemf sample: --fps and --seconds must be finite (at most 10000 fps, 3600 s)\n";
        return 2;
    }
    const std::size_t frames = static_cast<std::size_t>(std::floor(seconds * fps + 1e-9));
    if (frames < 1) {
        std::cerr << "nemf sample: --seconds * --fps gives no frame\n";
        return 2;
    }
    // Standard normals by Box-Muller over a 64-bit Mersenne Twister (its integers are the same on every platform;
    // std::log / std::cos may differ in the last bit between C libraries).
    std::mt19937_64 rng(args.seed);
    auto uniform = [&rng]() { return (double(rng() >> 11) + 0.5) * (1.0 / 9007199254740992.0); };
    auto normal = [&uniform]() {
        const double u1 = uniform();  // two statements: the order of the draws is fixed, not the compiler's
        const double u2 = uniform();
        return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
    };
    const bool use_prior = args.prior == "auto" && m.has_prior();
    const std::size_t dim = std::size_t{a.z_l_size} + a.z_g_size;
    std::vector<double> z(dim);
    for (double& v : z) v = normal();  // e ~ N(0, I_dim): z itself under N(0, I)
    if (use_prior) {
        // weights_format.md §12: z = mean + scale * e + factor^T u, u ~ N(0, I_rank) drawn after e.
        const nemf::prior_view& p = m.prior();
        for (std::size_t i = 0; i < dim; ++i) z[i] = double(p.mean[i]) + double(p.scale[i]) * z[i];
        for (std::uint32_t k = 0; k < p.rank; ++k) {
            const double u = normal();
            const float* row = p.factor + std::size_t{k} * dim;
            for (std::size_t i = 0; i < dim; ++i) z[i] += double(row[i]) * u;
        }
    }
    std::vector<float> z_l(a.z_l_size), z_g(a.z_g_size);
    for (std::size_t i = 0; i < z_l.size(); ++i) z_l[i] = float(z[i]);
    for (std::size_t i = 0; i < z_g.size(); ++i) z_g[i] = float(z[z_l.size() + i]);
    const double origin[3] = {0, 0, 0};
    reconstruction rec;
    const prep_result r = decode_latent(m, z_l, z_g, fps, frames, origin, rec);
    if (!r) {
        std::cerr << "nemf sample: " << r.message << "\n";
        return 1;
    }
    bvh_clip out;
    if (!write_latent_bvh("sample", m, rec, out) || !write_clip("sample", out, args.output)) return 1;
    std::printf("sampled z ~ %s (seed %llu) into %s: %zu frames at %g fps, %u joints (the training skeleton's names, offsets and unit); decode %.4f ms per frame\n",
                use_prior ? "the blob's PRIO prior" : "N(0, I)", args.seed, args.output.c_str(), frames, fps, a.num_joints, rec.decode_ms_total / double(frames));
    return 0;
}

struct interpolate_args {
    clip_options clip;
    std::string model, a, b, output;
    unsigned steps = 10;
    double fps = 0.0;
};

int run_interpolate(const interpolate_args& args) {
    using namespace nemf::motion;
    blob_file f;
    nemf::model m;
    if (!load_model("interpolate", args.model, f, m)) return 1;
    const nemf::architecture& a = m.arch();
    const double fps = args.fps > 0.0 ? args.fps : double(a.fps);
    if (!std::isfinite(fps) || fps > 10000.0) {
        std::cerr << "nemf interpolate: --fps must be a positive number up to 10000\n";
        return 2;
    }
    if (args.steps < 1 || args.steps > 1000) {
        std::cerr << "nemf interpolate: --steps must be between 1 and 1000\n";
        return 2;
    }
    bvh_clip ca, cb;
    prepared_clip pa, pb;
    skeleton_map map;
    if (!load_clip("interpolate", args.a, m, args.clip, ca, pa, map) || !load_clip("interpolate", args.b, m, args.clip, cb, pb, map))
        return 1;
    std::vector<float> zla, zga, zlb, zgb;
    prep_result r = encode_window(m, pa.features, 0, zla, zga);
    if (r) r = encode_window(m, pb.features, 0, zlb, zgb);
    if (!r) {
        std::cerr << "nemf interpolate: " << r.message << "\n";
        return 1;
    }
    const std::size_t seg = static_cast<std::size_t>(std::floor(double(a.clip_length) / double(a.fps) * fps + 1e-9));
    const double* oa = pa.features.find("trans")->data.data();
    const double* ob = pb.features.find("trans")->data.data();
    bvh_clip all;
    for (unsigned i = 1; i <= args.steps; ++i) {
        const float u = float(i) / float(args.steps + 1);  // endpoints excluded (as the authors' latent interpolation, src/application.py)
        std::vector<float> zl(zla.size()), zg(zga.size());
        for (std::size_t k = 0; k < zl.size(); ++k) zl[k] = (1.0f - u) * zla[k] + u * zlb[k];
        for (std::size_t k = 0; k < zg.size(); ++k) zg[k] = (1.0f - u) * zga[k] + u * zgb[k];
        const double origin[3] = {(1 - u) * oa[0] + u * ob[0], 0.0, (1 - u) * oa[2] + u * ob[2]};
        reconstruction rec;
        r = decode_latent(m, zl, zg, fps, seg, origin, rec);
        if (!r) {
            std::cerr << "nemf interpolate: " << r.message << "\n";
            return 1;
        }
        bvh_clip part;
        if (!write_latent_bvh("interpolate", m, rec, part)) return 1;
        if (i == 1) {
            all = part;
        } else {
            all.motion.insert(all.motion.end(), part.motion.begin(), part.motion.end());
            all.num_frames += part.num_frames;
        }
    }
    if (!write_clip("interpolate", all, args.output)) return 1;
    std::printf("interpolated the first windows of %s and %s in %u steps (z = lerp(z_A, z_B, i/%u), i = 1..%u) into %s: "
                "%zu frames per step, one step after another, at %g fps\n",
                args.a.c_str(), args.b.c_str(), args.steps, args.steps + 1, args.steps, args.output.c_str(), seg, fps);
    return 0;
}

// ---------------------------------------------------------------------------------------------
// inbetween (tools/motion/inbetween_tool.hpp does the work).

struct inbetween_args {
    clip_options clip;
    std::string model, input, output, report, method = "nemf";
    unsigned gap = 0, every = 0;
    // The defaults are the best recipe measured (docs/inbetweening.md): six solves of 25 iterations (the
    // mirror image and three time shifts of 24 frames, averaged), feet locked.
    unsigned iters = 25;
    double start = 0.0;
    unsigned frames = 0;  // 0: the model's clip length
    bool lock_feet = false, no_lock_feet = false;            // default: on for nemf, off for the baselines
    bool mirror_average = false, no_mirror_average = false;  // default: on for nemf when the skeleton map has a mirror
    bool no_warm_start = false;  // nemf: start from the plain encoders even when the model has LENM / GENM
    unsigned time_shifts = 0;     // views shifted in time by 0, +S, -S, ... frames, averaged; 0: 3 for nemf, 1 for direct
    unsigned shift_frames = 24;   // S
};

int run_inbetween_cmd(const inbetween_args& args, bool gap_given, bool every_given) {
    using namespace nemf::motion;
    if (gap_given == every_given) {
        std::cerr << "nemf inbetween: give exactly one of --gap N (hide N frames in the middle) or --every K (keyframes)\n";
        return 2;
    }
    inbetween_method method;
    if (!parse_method(args.method, method)) {
        std::cerr << "nemf inbetween: --method must be nemf, direct, slerp or inertialization (got '" << args.method << "')\n";
        return 2;
    }
    if (!std::isfinite(args.start) || args.start < 0.0) {
        std::cerr << "nemf inbetween: --start must be a non-negative number of seconds\n";
        return 2;
    }
    blob_file f;
    nemf::model m;
    if (!load_model("inbetween", args.model, f, m)) return 1;
    if (method == inbetween_method::direct && !m.has_inbetween_encoders()) {
        std::cerr << "nemf inbetween: --method direct: " << args.model
                  << " has no in-betweening encoders (LENM, GENM; weights_format.md section 13); make them with "
                     "PYTHONPATH=tools/python /usr/bin/python3 -m nemf_tools.direct --blob " << args.model << " --out DIR\n";
        return 1;
    }
    if (method == inbetween_method::direct && args.no_warm_start) {
        std::cerr << "nemf inbetween: --no-warm-start applies to --method nemf only\n";
        return 2;
    }
    const nemf::architecture& a = m.arch();
    const std::uint32_t L = a.clip_length;
    const std::uint32_t W = args.frames ? args.frames : L;
    if (W < 2 || W > L) {
        std::cerr << "nemf inbetween: --frames must be between 2 and the model's clip length " << L << "\n";
        return 2;
    }
    std::vector<std::uint8_t> observed(W);
    const nemf::result mr = gap_given ? nemf::gap_mask(W, args.gap, observed.data()) : nemf::keyframe_mask(W, args.every, observed.data());
    if (!mr) {
        std::cerr << "nemf inbetween: " << (gap_given ? "--gap: " : "--every: ") << mr.message << "\n";
        return 2;
    }
    bvh_clip clip;
    prepared_clip prep;
    skeleton_map map;
    if (!load_clip("inbetween", args.input, m, args.clip, clip, prep, map)) return 1;
    const double fps = double(a.fps);
    const long long first = std::llround(args.start * fps);
    const std::size_t T = prep.features.frames;
    if (static_cast<unsigned long long>(first) + W > T) {
        std::cerr << "nemf inbetween: " << args.input << " is too short: it has " << T << " frames at " << fps << " fps ("
                  << double(T - 1) / fps << " s from its first frame kept); a " << W << "-frame window from --start "
                  << args.start << " s (frame " << first << ") needs " << first + W << "\n";
        return 1;
    }
    motion_window target;
    prep_result r = cut_window(prep, first, W, target);
    if (!r) {
        std::cerr << "nemf inbetween: " << r.message << "\n";
        return 1;
    }
    inbetween_settings settings;
    settings.method = method;
    settings.solver.max_iterations = args.iters;
    const bool is_nemf = method == inbetween_method::nemf, learned = is_nemf || method == inbetween_method::direct;
    // feet locked and the mirror image averaged in by default for the learned methods (nemf, direct), not for
    // the baselines
    settings.lock_feet = args.lock_feet || (!args.no_lock_feet && learned);
    settings.warm_start = !args.no_warm_start;
    if (args.mirror_average && !prep.poses.skel.has_mirror) {
        std::cerr << "nemf inbetween: --mirror-average: the skeleton map '" << map.name << "' has no mirror plane\n";
        return 2;
    }
    settings.mirror_average = args.mirror_average || (!args.no_mirror_average && learned && prep.poses.skel.has_mirror);
    settings.time_shift_views = args.time_shifts ? args.time_shifts : (is_nemf ? 3u : 1u);
    settings.time_shift_frames = args.shift_frames;
    if (settings.time_shift_views > 1 && args.shift_frames >= W) {
        std::cerr << "nemf inbetween: --shift-frames must be below the window's " << W << " frames\n";
        return 2;
    }
    inbetween_outcome res;
    r = run_inbetween(m, prep.poses.skel, target, observed, settings, res);
    if (!r) {
        std::cerr << "nemf inbetween: " << r.message << "\n";
        return 1;
    }
    bvh_clip out;
    r = reconstruction_to_bvh(clip, map.source, window_as_reconstruction(res.motion), map.unit_to_metres, out);
    if (!r) {
        std::cerr << "nemf inbetween: " << r.message << "\n";
        return 1;
    }
    if (!write_clip("inbetween", out, args.output)) return 1;
    const std::uint32_t n_obs = nemf::count_observed(observed.data(), W);
    std::printf("in-betweened %s (%s, frames %lld..%lld at %g fps, %u observed, %u generated) with %s into %s: %u frames; "
                "%.2f ms\n",
                args.input.c_str(), gap_given ? ("gap " + std::to_string(args.gap)).c_str() : ("every " + std::to_string(args.every)).c_str(),
                first, first + W - 1, fps, n_obs, W - n_obs, method_name(method), args.output.c_str(), W, res.total_ms);

    // Errors on the hidden frames against the input (which has them). L2P's std: the input clip's own
    // W-frame windows (stride W/2), canonicalised like the metrics.
    std::vector<motion_window> stats_windows;
    for (long long s0 : evaluation_window_starts(T, W, std::max<std::uint32_t>(1, W / 2))) {
        stats_windows.emplace_back();
        r = cut_window(prep, s0, W, stats_windows.back());
        if (!r) break;
    }
    std::vector<const motion_window*> ptrs;
    for (const motion_window& w : stats_windows) ptrs.push_back(&w);
    position_normaliser norm;
    inbetween_metrics met;
    if (r) r = normaliser_from_windows(ptrs, reference_frame(observed), norm);
    if (r) r = inbetween_metrics_of(target, res.motion, observed, gap_given, norm, prep.poses.skel, prep.features.floor_height, met);
    if (!r) {
        std::cerr << "nemf inbetween: metrics: " << r.message << "\n";
        return 1;
    }
    std::printf("hidden frames: L2P %.4f, L2Q %.4f, NPSS %.5f, world position error %.2f cm, foot skating %.3f cm (input "
                "%.3f cm); observed frames: max %.2g deg, %.2g mm from the input\n",
                met.l2p, met.l2q, met.npss, met.global_position_cm, met.foot_skating_cm, met.foot_skating_gt_cm,
                met.observed_max_rotation_deg, met.observed_max_position_mm);
    if (method == inbetween_method::nemf && args.iters > 0)
        std::printf("solve: %u iterations%s in %.1f ms, energy %.5g -> %.5g (best at iteration %u)\n", res.report.iterations,
                    settings.mirror_average || settings.time_shift_views > 1
                        ? " (and as many on each mirrored or time-shifted view; the energies are the window's)"
                        : "",
                    res.solve_ms, double(res.report.initial_energy), double(res.report.best_energy), res.report.best_iteration);

    if (!args.report.empty()) {
        nlohmann::json j;
        j["model"] = args.model;
        j["input"] = args.input;
        j["output"] = args.output;
        j["method"] = method_name(method);
        j["mirror_average"] = settings.mirror_average;  // true: the energy log is the unmirrored solve's
        j["lock_feet"] = settings.lock_feet;
        j["time_shift_views"] = learned ? settings.time_shift_views : 1u;  // >1: the energy log is view 0's
        j["time_shift_frames"] = args.shift_frames;
        j["fps"] = fps;
        j["frames"] = W;
        j["start_s"] = args.start;
        j["start_frame"] = first;
        nlohmann::json mask;
        mask["kind"] = gap_given ? "gap" : "every";
        mask["value"] = gap_given ? args.gap : args.every;
        std::vector<std::uint32_t> obs_list;
        for (std::uint32_t i = 0; i < W; ++i)
            if (observed[i]) obs_list.push_back(i);
        mask["observed"] = obs_list;
        mask["observed_count"] = n_obs;
        mask["hidden_count"] = W - n_obs;
        j["mask"] = mask;
        nlohmann::json solve;
        solve["total_ms"] = res.total_ms;
        solve["definition"] = "wall time of the whole method on one thread: the baseline call, for nemf SLERP + features "
                              "+ encoders (or, warm-started, direct_latents) + solve_latents + decode_window + "
                              "honour_constraints, for direct direct_latents + decode_window + honour_constraints; "
                              "each view's for nemf and direct with the mirror average or time shifts, and the "
                              "averaging; lock_feet included when on";
        if (method == inbetween_method::direct) solve["direct_latents_ms"] = res.direct_ms;
        if (method == inbetween_method::nemf) {
            solve["warm_start"] = res.warm_started;  // started from direct_latents' z (the model has LENM / GENM)
            if (res.warm_started) solve["direct_latents_ms"] = res.direct_ms;
            solve["iterations_requested"] = args.iters;
            solve["iterations"] = res.report.iterations;
            solve["solve_latents_ms"] = res.solve_ms;
            solve["initial_energy"] = res.report.initial_energy;
            solve["best_energy"] = res.report.best_energy;
            solve["best_iteration"] = res.report.best_iteration;
            const char* reasons[] = {"iterations", "time_budget", "converged", "error"};
            solve["stop_reason"] = reasons[static_cast<int>(res.report.reason) & 3];
            solve["energy_per_iteration"] = res.energy;
        } else {
            solve["energy_per_iteration"] = nlohmann::json::array();
        }
        j["solve"] = solve;
        nlohmann::json e;
        e["hidden_frames"] = met.hidden_frames;
        e["l2p"] = met.l2p;
        e["l2q"] = met.l2q;
        e["npss"] = met.npss;
        e["global_position_cm"] = met.global_position_cm;
        e["local_position_cm"] = met.local_position_cm;
        e["foot_skating_cm"] = met.foot_skating_cm;
        e["foot_skating_input_cm"] = met.foot_skating_gt_cm;
        e["foot_skating_frames"] = met.foot_skating_frames;
        e["observed_max_rotation_deg"] = met.observed_max_rotation_deg;
        e["observed_max_position_mm"] = met.observed_max_position_mm;
        e["definition"] =
            "LaFAN1 (Harvey et al. 2020) on the hidden frames: L2P = mean over hidden frames of the L2 norm over joints and "
            "coordinates of the world-position error divided per joint coordinate by the std of the input clip's own " +
            std::to_string(W) + "-frame windows (stride " + std::to_string(std::max<std::uint32_t>(1, W / 2)) +
            "), positions canonicalised as LaFAN1 (root mean horizontal position to 0, root facing at the last observed frame "
            "before the first hidden one turned to +z); L2Q = the same norm over joints of global w-first quaternions (ground "
            "truth continuous in time, prediction signed nearest it); NPSS on the global quaternions of the hidden frames (gap) "
            "or the whole window (every); foot skating (the authors' src/evaluation.py) with y up on hidden frames (gap) or all frames (every); "
            "global/local position errors: mean |error| over hidden frames and joints of world / root-relative positions";
        j["errors"] = e;
        std::ofstream o(args.report);
        if (!o) {
            std::cerr << "nemf inbetween: cannot write '" << args.report << "'\n";
            return 1;
        }
        o << j.dump(2) << "\n";
        if (!o) {
            std::cerr << "nemf inbetween: write to '" << args.report << "' failed\n";
            return 1;
        }
    }
    return 0;
}

// ---------------------------------------------------------------------------------------------
// renavigate (tools/motion/renavigate_tool.hpp does the work).

struct renavigate_args {
    clip_options clip;
    // The defaults are the recipe measured best on the validation walks (docs/renavigating.md): 100 Adam
    // steps from the encoders of the reroot motion, the trajectory weighted 30 (the authors: 600 steps, 1),
    // feet locked for nemf; reroot stays the plain baseline unless --lock-feet.
    std::string model, input, output, report, path, method = "nemf", sine, weights = "30,0.5,1", init = "reroot", reference_out;
    float lr = 0.1f;
    double line = 0.0, circle = 0.0, start = 0.0;
    unsigned frames = 0;  // 0: the model's clip length
    unsigned iters = 100;
    bool lock_feet = false, no_lock_feet = false;  // neither: the method's default (nemf on, reroot off)
};

// The path of the command line: exactly one of --path, --line, --circle, --sine.
bool renavigate_path_spec(const renavigate_args& args, bool line_given, bool circle_given, nemf::motion::path_spec& spec) {
    using nemf::motion::path_kind;
    const int given = int(!args.path.empty()) + int(line_given) + int(circle_given) + int(!args.sine.empty());
    if (given != 1) {
        std::cerr << "nemf renavigate: give exactly one of --path PATH.json, --line METRES, --circle RADIUS, --sine AMPLITUDE,PERIOD\n";
        return false;
    }
    if (line_given) spec.kind = path_kind::line, spec.length = args.line;
    if (circle_given) spec.kind = path_kind::circle, spec.radius = args.circle;
    if (!args.sine.empty()) {
        spec.kind = path_kind::sine;
        const std::size_t comma = args.sine.find(',');
        char* end = nullptr;
        bool ok = comma != std::string::npos;
        if (ok) {
            const std::string a = args.sine.substr(0, comma), b = args.sine.substr(comma + 1);
            spec.amplitude = std::strtod(a.c_str(), &end);
            ok = !a.empty() && *end == '\0';
            spec.period = std::strtod(b.c_str(), &end);
            ok = ok && !b.empty() && *end == '\0';
        }
        if (!ok || !std::isfinite(spec.amplitude) || !(spec.period > 0.0) || !std::isfinite(spec.period)) {
            std::cerr << "nemf renavigate: --sine takes AMPLITUDE,PERIOD in metres, a finite amplitude and a positive period (got '"
                      << args.sine << "')\n";
            return false;
        }
    }
    if (!args.path.empty()) {
        spec.kind = path_kind::points;
        std::ifstream in(args.path);
        if (!in) {
            std::cerr << "nemf renavigate: cannot open '" << args.path << "'\n";
            return false;
        }
        const nlohmann::json j = nlohmann::json::parse(in, nullptr, false);
        if (j.is_discarded() || !j.is_object() || !j.contains("points") || !j["points"].is_array()) {
            std::cerr << "nemf renavigate: " << args.path << ": expected {\"points\": [[x, z], ...]}\n";
            return false;
        }
        for (const auto& p : j["points"]) {
            if (!p.is_array() || p.size() != 2 || !p[0].is_number() || !p[1].is_number()) {
                std::cerr << "nemf renavigate: " << args.path << ": point " << spec.points.size() / 2
                          << " is not a pair of numbers [x, z]\n";
                return false;
            }
            spec.points.push_back(p[0].get<double>());
            spec.points.push_back(p[1].get<double>());
        }
    }
    return true;
}

int run_renavigate_cmd(const renavigate_args& args, bool line_given, bool circle_given) {
    using namespace nemf::motion;
    path_spec spec;
    if (!renavigate_path_spec(args, line_given, circle_given, spec)) return 2;
    renavigate_settings settings;
    if (args.method == "nemf") {
        settings.method = renavigate_method::nemf;
    } else if (args.method == "reroot") {
        settings.method = renavigate_method::reroot;
    } else {
        std::cerr << "nemf renavigate: --method must be nemf or reroot (got '" << args.method << "')\n";
        return 2;
    }
    if (args.init == "reroot" || args.init == "reference") {
        settings.init = args.init == "reroot" ? renavigate_init::reroot : renavigate_init::reference;
    } else {
        std::cerr << "nemf renavigate: --init must be reroot or reference (got '" << args.init << "')\n";
        return 2;
    }
    if (!std::isfinite(args.start) || args.start < 0.0) {
        std::cerr << "nemf renavigate: --start must be a non-negative number of seconds\n";
        return 2;
    }
    blob_file f;
    nemf::model m;
    if (!load_model("renavigate", args.model, f, m)) return 1;
    const std::uint32_t L = m.arch().clip_length;
    const std::uint32_t W = args.frames ? args.frames : L;
    if (W < 2 || W > L) {
        std::cerr << "nemf renavigate: --frames must be between 2 and the model's clip length " << L << "\n";
        return 2;
    }
    bvh_clip clip;
    prepared_clip prep;
    skeleton_map map;
    if (!load_clip("renavigate", args.input, m, args.clip, clip, prep, map)) return 1;
    const double fps = double(m.arch().fps);
    const long long first = std::llround(args.start * fps);
    const std::size_t T = prep.features.frames;
    if (static_cast<unsigned long long>(first) + W > T) {
        std::cerr << "nemf renavigate: " << args.input << " is too short: it has " << T << " frames at " << fps
                  << " fps; a " << W << "-frame reference from --start " << args.start << " s (frame " << first << ") needs "
                  << first + W << "\n";
        return 1;
    }
    motion_window ref;
    prep_result r = cut_window(prep, first, W, ref);
    std::vector<float> path;
    if (r) r = make_path(spec, ref, W, path);
    if (!r) {
        std::cerr << "nemf renavigate: " << r.message << "\n";
        return 1;
    }
    settings.options.max_iterations = args.iters;
    settings.options.learning_rate = args.lr;
    settings.lock_feet = args.lock_feet || (!args.no_lock_feet && settings.method == renavigate_method::nemf);
    settings.lock_feet = args.lock_feet || (!args.no_lock_feet && settings.method == renavigate_method::nemf);
    {
        float w[3];
        char tail = 0;
        if (std::sscanf(args.weights.c_str(), "%f,%f,%f%c", &w[0], &w[1], &w[2], &tail) != 3 || !(w[0] >= 0.0f) ||
            !(w[1] >= 0.0f) || !(w[2] >= 0.0f) || !std::isfinite(w[0] + w[1] + w[2])) {
            std::cerr << "nemf renavigate: --weights takes TRAJECTORY,POSITION,ANGLE, three finite numbers >= 0 (got '" << args.weights
                      << "')\n";
            return 2;
        }
        settings.options.trajectory = w[0], settings.options.position = w[1], settings.options.angle = w[2];
    }
    renavigate_outcome res;
    r = run_renavigate(m, prep.poses.skel, ref, path, W, settings, res);
    renavigate_measures met;
    if (r) r = renavigate_measures_of(m, prep.poses.skel, res.motion, ref, path, prep.features.floor_height, met);
    if (!r) {
        std::cerr << "nemf renavigate: " << r.message << "\n";
        return 1;
    }
    bvh_clip out;
    r = reconstruction_to_bvh(clip, map.source, window_as_reconstruction(res.motion), map.unit_to_metres, out);
    if (!r) {
        std::cerr << "nemf renavigate: " << r.message << "\n";
        return 1;
    }
    if (!write_clip("renavigate", out, args.output)) return 1;
    if (!args.reference_out.empty()) {
        bvh_clip rb;
        r = reconstruction_to_bvh(clip, map.source, window_as_reconstruction(ref), map.unit_to_metres, rb);
        if (!r) {
            std::cerr << "nemf renavigate: " << r.message << "\n";
            return 1;
        }
        if (!write_clip("renavigate", rb, args.reference_out)) return 1;
    }
    std::printf("re-navigated %s (frames %lld..%lld at %g fps) with %s into %s: %u frames; %.1f ms\n", args.input.c_str(), first,
                first + W - 1, fps, args.method.c_str(), args.output.c_str(), W, res.total_ms);
    std::printf("trajectory error %.2f cm, style distance %.4g, foot skating %.3f cm (reference %.3f cm)\n", met.trajectory_error_cm,
                met.style_distance, met.foot_skating_cm, met.foot_skating_reference_cm);
    if (settings.method == renavigate_method::nemf)
        std::printf("solve: %u iterations in %.1f ms, energy %.5g -> %.5g (best at iteration %u)\n", res.report.iterations,
                    res.solve_ms, double(res.report.initial_energy), double(res.report.best_energy), res.report.best_iteration);
    if (!args.report.empty()) {
        nlohmann::json j;
        j["model"] = args.model;
        j["input"] = args.input;
        j["output"] = args.output;
        j["method"] = args.method;
        j["fps"] = fps;
        j["frames"] = W;
        j["start_frame"] = first;
        const char* kinds[] = {"points", "line", "circle", "sine"};
        nlohmann::json p;
        p["kind"] = kinds[static_cast<int>(spec.kind)];
        if (spec.kind == path_kind::line) p["length_m"] = spec.length;
        if (spec.kind == path_kind::circle) p["radius_m"] = spec.radius;
        if (spec.kind == path_kind::sine) p["amplitude_m"] = spec.amplitude, p["period_m"] = spec.period;
        if (spec.kind == path_kind::points) p["file"] = args.path;
        nlohmann::json pts = nlohmann::json::array();
        for (std::uint32_t i = 0; i < W; ++i) pts.push_back({path[3 * i], path[3 * i + 2]});
        p["points"] = pts;  // [x, z] per output frame, metres
        j["path"] = p;
        nlohmann::json e;
        e["trajectory_error_cm"] = met.trajectory_error_cm;
        e["style_distance"] = met.style_distance;
        e["foot_skating_cm"] = met.foot_skating_cm;
        e["foot_skating_reference_cm"] = met.foot_skating_reference_cm;
        e["definition"] = "trajectory error: mean over frames of the horizontal distance of the root to the path; style distance: "
                          "the soft-DTW divergence (gamma 0.1) of canonical joint positions (include/nemf/renavigate.hpp) of the "
                          "output against the reference; foot skating: the authors' src/evaluation.py over all frames, y up";
        j["measures"] = e;
        nlohmann::json solve;
        solve["total_ms"] = res.total_ms;
        if (settings.method == renavigate_method::nemf) {
            solve["iterations"] = res.report.iterations;
            solve["renavigate_ms"] = res.solve_ms;
            solve["initial_energy"] = res.report.initial_energy;
            solve["best_energy"] = res.report.best_energy;
            solve["best_iteration"] = res.report.best_iteration;
            solve["energy_per_iteration"] = res.energy;
        }
        j["solve"] = solve;
        std::ofstream o(args.report);
        if (!o || !(o << j.dump(2) << "\n")) {
            std::cerr << "nemf renavigate: cannot write '" << args.report << "'\n";
            return 1;
        }
    }
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"nemf: Neural Motion Fields runtime tool"};
    app.require_subcommand(1);

    std::string info_model;
    CLI::App* info = app.add_subcommand("info", "Print a model's architecture, parameter count, size and checksum");
    info->add_option("MODEL", info_model, "model blob (.nemf)")->required();

    decode_args d;
    CLI::App* decode = app.add_subcommand("decode", "Decode frames i = 0..N-1 at i/F seconds into JSON");
    decode->add_option("MODEL", d.model, "model blob (.nemf)")->required();
    decode->add_option("--z", d.z, "latents as JSON {\"z_l\": [...], \"z_g\": [...], \"origin\": [x, y, z]} (nemf encode "
                                   "writes it; zeros when absent; origin: where a BVH output's root path starts, metres)");
    decode->add_option("--fps", d.fps, "output frame rate F (default: the model's)")->check(CLI::PositiveNumber);
    auto* frames_opt = decode->add_option("--frames", d.frames, "number of frames N")->check(CLI::PositiveNumber);
    auto* seconds_opt = decode->add_option("--seconds", d.seconds, "duration S: N = floor(S * F)")->check(CLI::NonNegativeNumber);
    frames_opt->excludes(seconds_opt);
    decode->add_option("-o,--output", d.output, "output JSON file, or a BVH file (name ending in .bvh: the model's skeleton, root path from the origin)")->required();

    reconstruct_args ra;
    CLI::App* recon = app.add_subcommand("reconstruct", "Encode a BVH clip window by window and decode it back as BVH");
    recon->add_option("MODEL", ra.model, "model blob (.nemf) with encoders")->required();
    recon->add_option("IN", ra.input, "input BVH (joints the model's skeleton map, or --skeleton-map, finds)")->required();
    recon->add_option("-o,--output", ra.output, "output BVH")->required();
    recon->add_option("--fps", ra.fps, "output frame rate F (default: the model's)")->check(CLI::PositiveNumber);
    recon->add_option("--stride", ra.stride, "window stride in model frames, at most half a window (default 64)")->check(CLI::PositiveNumber);
    recon->add_option("--refine", ra.refine, "latent optimisation iterations on all frames after encoding (default 0)")
        ->check(CLI::Range(0u, 100000u));
    recon->add_flag("--mirror-average", ra.mirror_average,
                    "also encode and decode the left-right mirror image and average the two (twice the cost)");
    recon->add_option("--report", ra.report, "JSON report: decode time, errors, foot skating");
    add_clip_options(recon, ra.clip);

    encode_args ea;
    CLI::App* enc = app.add_subcommand("encode", "Encode a BVH clip's windows into latents z_l, z_g (JSON that decode --z reads)");
    enc->add_option("MODEL", ea.model, "model blob (.nemf) with encoders")->required();
    enc->add_option("IN", ea.input, "input BVH (joints the model's skeleton map, or --skeleton-map, finds)")->required();
    enc->add_option("-o,--output", ea.output, "output JSON: z_l, z_g and origin of the first window, and every window's")->required();
    auto* enc_start = enc->add_option("--start", ea.start, "one window from this many seconds (default: every window reconstruct uses)");
    auto* enc_frames = enc->add_option("--frames", ea.frames, "one window of W frames (default and maximum: the encoders' window)")
                           ->check(CLI::PositiveNumber);
    enc->add_option("--stride", ea.stride, "window stride in model frames when encoding every window (default 64)")
        ->check(CLI::PositiveNumber);
    add_clip_options(enc, ea.clip);

    sample_args sa;
    CLI::App* sample = app.add_subcommand(
        "sample", "Decode z drawn from the blob's PRIO prior (or N(0, I) without one) as a BVH of the model's skeleton");
    sample->add_option("MODEL", sa.model, "model blob (.nemf)")->required();
    sample->add_option("-o,--output", sa.output, "output BVH")->required();
    sample->add_option("--seed", sa.seed, "random seed (default 0)");
    sample->add_option("--fps", sa.fps, "output frame rate F (default: the model's)")->check(CLI::PositiveNumber);
    sample->add_option("--seconds", sa.seconds, "duration (default: one clip length)")->check(CLI::PositiveNumber);
    sample->add_option("--prior", sa.prior,
                       "auto (default): the blob's PRIO prior when it has one (weights_format.md section 12), else N(0, I); "
                       "standard: N(0, I)")
        ->check(CLI::IsMember({"auto", "standard"}));

    interpolate_args ia;
    CLI::App* interp = app.add_subcommand("interpolate", "Decode latent interpolations between two BVH clips (He et al. 2022: latent interpolation)");
    interp->add_option("MODEL", ia.model, "model blob (.nemf) with encoders")->required();
    interp->add_option("A", ia.a, "first BVH clip")->required();
    interp->add_option("B", ia.b, "second BVH clip")->required();
    interp->add_option("-o,--output", ia.output, "output BVH (the steps one after another)")->required();
    interp->add_option("--steps", ia.steps, "interpolants, endpoints excluded (default 10)")->check(CLI::PositiveNumber);
    interp->add_option("--fps", ia.fps, "output frame rate F (default: the model's)")->check(CLI::PositiveNumber);
    add_clip_options(interp, ia.clip);

    inbetween_args ba;
    CLI::App* inb = app.add_subcommand("inbetween", "Fill hidden frames of a BVH window: NeMF latent optimisation or a baseline");
    inb->add_option("MODEL", ba.model, "model blob (.nemf) with encoders")->required();
    inb->add_option("IN", ba.input, "input BVH (joints the model's skeleton map, or --skeleton-map, finds)")->required();
    inb->add_option("-o,--output", ba.output, "output BVH: the window's frames at the model's fps")->required();
    auto* gap_opt = inb->add_option("--gap", ba.gap, "hide N frames e..e+N-1, e = (W - N) // 2")->check(CLI::PositiveNumber);
    auto* every_opt = inb->add_option("--every", ba.every, "observe frames 0, K, 2K, ... and the last")->check(CLI::PositiveNumber);
    gap_opt->excludes(every_opt);
    inb->add_option("--method", ba.method,
                    "nemf (default), direct (the in-betweening encoders' z, no iterations; needs LENM / GENM), slerp or "
                    "inertialization");
    inb->add_flag("--no-warm-start", ba.no_warm_start,
                  "nemf: start the solver from the plain encoders on the SLERP in-between even when the model has the "
                  "in-betweening encoders (default: from their z)");
    inb->add_option("--iters", ba.iters, "Adam iterations per solve for nemf (default 25; 0: encoder initialisation only)")
        ->check(CLI::Range(0u, 100000u));
    inb->add_option("--start", ba.start, "window start in seconds from the first frame kept (default 0)")->check(CLI::NonNegativeNumber);
    inb->add_option("--frames", ba.frames, "window length W (default and maximum: the model's clip length)")->check(CLI::PositiveNumber);
    inb->add_option("--report", ba.report, "JSON report: energy per iteration, solve time, hidden-frame errors");
    auto* ib_lock = inb->add_flag("--lock-feet", ba.lock_feet,
                                  "hold feet in floor contact in place on the generated frames (two-bone IK; default for nemf "
                                  "and direct)");
    inb->add_flag("--no-lock-feet", ba.no_lock_feet, "leave the feet as the method made them (default for the baselines)")
        ->excludes(ib_lock);
    auto* ib_mirror = inb->add_flag("--mirror-average", ba.mirror_average,
                                    "nemf, direct: also in-between the left-right mirror image and average the two (twice "
                                    "the cost; default when the skeleton map has a mirror)");
    inb->add_flag("--no-mirror-average", ba.no_mirror_average, "nemf, direct: no mirror image")->excludes(ib_mirror);
    inb->add_option("--time-shifts", ba.time_shifts,
                    "nemf, direct: in-between N views of the window shifted by 0, +S, -S, +2S, ... frames and "
                    "average them (N times the cost; default 3 for nemf, 1 for direct)")
        ->check(CLI::Range(1u, 64u));
    inb->add_option("--shift-frames", ba.shift_frames, "nemf, direct: the time shift S of --time-shifts (default 24)")
        ->check(CLI::Range(1u, 100000u));
    add_clip_options(inb, ba.clip);

    renavigate_args rn;
    CLI::App* ren = app.add_subcommand("renavigate", "Redirect a BVH motion along a new root path, keeping its style (He et al. 2022: re-navigating)");
    ren->add_option("MODEL", rn.model, "model blob (.nemf) with encoders")->required();
    ren->add_option("REF", rn.input, "reference BVH (joints the model's skeleton map, or --skeleton-map, finds)")->required();
    ren->add_option("-o,--output", rn.output, "output BVH: W frames at the model's fps")->required();
    ren->add_option("--path", rn.path, "target path as JSON {\"points\": [[x, z], ...]}: one ground point (metres) per output frame");
    auto* line_opt = ren->add_option("--line", rn.line, "a straight path of METRES along the reference's first heading");
    auto* circle_opt = ren->add_option("--circle", rn.circle, "a circle of RADIUS metres from the reference's first heading, at its pace");
    ren->add_option("--sine", rn.sine, "AMPLITUDE,PERIOD (metres): a sine about the reference's first heading, at its pace");
    ren->add_option("--frames", rn.frames, "window length W (default and maximum: the model's clip length)")->check(CLI::PositiveNumber);
    ren->add_option("--start", rn.start, "reference start in seconds (default 0)");
    ren->add_option("--iters", rn.iters, "Adam iterations for nemf (default 100; the authors' 600)")->check(CLI::Range(0u, 100000u));
    ren->add_option("--method", rn.method, "nemf (default) or reroot (the reference moved onto the path, no model)");
    ren->add_option("--weights", rn.weights, "TRAJECTORY,POSITION,ANGLE energy weights (default 30,0.5,1; the authors' 1,0.5,1)");
    auto* lock_opt = ren->add_flag("--lock-feet", rn.lock_feet,
                                   "hold feet in floor contact in place (two-bone IK) after the method (default for nemf)");
    ren->add_flag("--no-lock-feet", rn.no_lock_feet, "leave the feet as the method made them (default for reroot)")->excludes(lock_opt);
    ren->add_option("--init", rn.init, "nemf's start: the encoders of the reroot motion (default) or of the reference (the authors')");
    ren->add_option("--lr", rn.lr, "Adam learning rate (default 0.1)")->check(CLI::PositiveNumber);
    ren->add_option("--report", rn.report, "JSON report: trajectory error, style distance, foot skating, solve time, the path");
    ren->add_option("--write-reference", rn.reference_out, "also write the reference window as the tool read it (BVH, the model's fps)");
    add_clip_options(ren, rn.clip);

    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        return app.exit(e) == 0 ? 0 : 2;
    }
    if (*info) return run_info(info_model);
    if (*recon) return run_reconstruct(ra);
    if (*enc) return run_encode(ea, enc_start->count() > 0, enc_frames->count() > 0);
    if (*sample) return run_sample(sa);
    if (*interp) return run_interpolate(ia);
    if (*inb) return run_inbetween_cmd(ba, gap_opt->count() > 0, every_opt->count() > 0);
    if (*ren) return run_renavigate_cmd(rn, line_opt->count() > 0, circle_opt->count() > 0);
    if (frames_opt->count() == 0 && seconds_opt->count() == 0) {
        std::cerr << "nemf decode: give --frames N or --seconds S\n";
        return 2;
    }
    return run_decode(d);
}
