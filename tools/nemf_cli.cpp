// nemf: the command-line tool.
//   nemf info MODEL
//   nemf decode MODEL [--z Z.json] [--fps F] (--frames N | --seconds S) -o OUT.json
// Tools may do file I/O and print; the library headers never do.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "nemf/nemf.hpp"

namespace {

// A whole file in 64-aligned memory (the blob is used in place from here).
struct blob_file {
    std::vector<unsigned char> storage;
    unsigned char* data = nullptr;
    std::size_t size = 0;
};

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
    out.size = static_cast<std::size_t>(n);
    out.storage.assign(out.size + 64, 0);
    const auto addr = reinterpret_cast<std::uintptr_t>(out.storage.data());
    out.data = out.storage.data() + (64 - addr % 64) % 64;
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

int run_info(const std::string& path) {
    blob_file f;
    std::string error;
    if (!read_blob(path, f, error)) {
        std::cerr << "nemf info: " << error << "\n";
        return 1;
    }
    nemf::model m;
    const nemf::result r = nemf::model::create(f.data, f.size, m);
    if (!r) {
        std::cerr << "nemf info: '" << path << "' is not a valid model: " << nemf::status_name(r.code) << ": " << r.message
                  << "\n";
        return 1;
    }
    const nemf::architecture& a = m.arch();
    std::printf("model          %s\n", path.c_str());
    std::printf("format         nemf blob version %u, %s bytes\n", m.format(), grouped(m.size_bytes()).c_str());
    std::printf("checksum       0x%08x (CRC-32, verified ok)\n", m.stored_checksum());
    std::printf("kind           %s\n", kind_name(a.kind));
    std::printf("parameters     %s\n", grouped(m.parameter_count()).c_str());
    std::printf("tensors        %u (f32)\n", m.tensor_count());
    std::printf("hidden         %u\n", a.hidden);
    std::printf("layers         %u (local head after layer %u", a.num_layers, a.local_head_layer);
    if (a.has_global_head()) std::printf(", global head after layer %u", a.global_head_layer);
    std::printf(")\n");
    std::printf("PE bandwidth   %u (width %u)\n", a.pe_bandwidth, a.pe_width());
    std::printf("latents        z_l %u, z_g %u\n", a.z_l_size, a.z_g_size);
    std::printf("heads          local %u, global %u\n", a.local_out, a.global_out);
    std::printf("clip           %u frames at %g fps (t = 2k/%u - 1)\n", a.clip_length, double(a.fps), a.clip_length);
    std::printf("joints         %u, root transform %s\n", a.num_joints, a.root_transform ? "on (joint 0 := I)" : "off");
    for (std::uint32_t i = 0; i < a.num_layers; ++i) {
        const nemf::layer_info& l = a.layers[i];
        std::printf("  layer %-2u     [", i);
        for (std::uint32_t k = 0; k < l.num_inputs; ++k) std::printf("%s%s", k ? ", " : "", input_name(l.inputs[k]));
        std::printf("] %u -> %u%s%s\n", l.in_features, a.hidden, l.layer_norm ? ", LayerNorm" : "", l.relu ? ", ReLU" : "");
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

int run_decode(const decode_args& args) {
    blob_file f;
    std::string error;
    if (!read_blob(args.model, f, error)) {
        std::cerr << "nemf decode: " << error << "\n";
        return 1;
    }
    nemf::model m;
    const nemf::result r = nemf::model::create(f.data, f.size, m);
    if (!r) {
        std::cerr << "nemf decode: '" << args.model << "' is not a valid model: " << nemf::status_name(r.code) << ": "
                  << r.message << "\n";
        return 1;
    }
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
    decode->add_option("--z", d.z, "latents as JSON {\"z_l\": [...], \"z_g\": [...]} (zeros when absent)");
    decode->add_option("--fps", d.fps, "output frame rate F (default: the model's)")->check(CLI::PositiveNumber);
    auto* frames_opt = decode->add_option("--frames", d.frames, "number of frames N")->check(CLI::PositiveNumber);
    auto* seconds_opt = decode->add_option("--seconds", d.seconds, "duration S: N = floor(S * F)")->check(CLI::NonNegativeNumber);
    frames_opt->excludes(seconds_opt);
    decode->add_option("-o,--output", d.output, "output JSON file")->required();

    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        return app.exit(e) == 0 ? 0 : 2;
    }
    if (*info) return run_info(info_model);
    if (frames_opt->count() == 0 && seconds_opt->count() == 0) {
        std::cerr << "nemf decode: give --frames N or --seconds S\n";
        return 2;
    }
    return run_decode(d);
}
