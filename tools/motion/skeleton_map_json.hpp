// nemf tools: skeleton maps (weights_format.md §11) from JSON text, and the map of a model.
// Kept apart from motion_prep.hpp because it needs nlohmann/json (the cross builds of the tests do not).
#pragma once

#include <fstream>
#include <iterator>
#include <string>

#include <nlohmann/json.hpp>

#include "motion/motion_prep.hpp"
#include "nemf/blob.hpp"

namespace nemf {
namespace motion {

// Parses and checks a map (the rules nemf_tools.skeleton_map applies); the message names the key at fault.
inline prep_result parse_skeleton_map(const char* text, std::size_t size, skeleton_map& out,
                                      const std::string& label = "skeleton map") {
    out = skeleton_map();
    const nlohmann::json d = nlohmann::json::parse(text, text + size, nullptr, /*allow_exceptions=*/false);
    auto bad = [&](const std::string& m) { return prep_fail(label + ": " + m); };
    if (d.is_discarded()) return bad("not JSON");
    if (!d.is_object()) return bad("must be a JSON object");
    for (const char* k : {"unit_to_metres", "up", "joints", "contacts", "feet"})
        if (!d.contains(k)) return bad(std::string("lacks the field '") + k + "'");
    if (d.contains("name") && d["name"].is_string()) out.name = d["name"].get<std::string>();
    const auto& u = d["unit_to_metres"];
    if (!u.is_number() || !(u.get<double>() > 0.0) || !std::isfinite(u.get<double>()))
        return bad("unit_to_metres must be a positive number");
    out.unit_to_metres = u.get<double>();
    const auto& up = d["up"];
    if (!up.is_string() || (up != "x" && up != "y" && up != "z")) return bad("up must be \"x\", \"y\" or \"z\"");
    out.up_axis = up.get<std::string>()[0] - 'x';
    const auto& j = d["joints"];
    if (!j.is_array() || j.empty()) return bad("joints must be a non-empty list of [model joint, source joint] pairs");
    for (const auto& e : j) {
        if (!e.is_array() || e.size() != 2 || !e[0].is_string() || !e[1].is_string() ||
            e[0].get<std::string>().empty() || e[1].get<std::string>().empty())
            return bad("joints must be a non-empty list of [model joint, source joint] pairs");
        const std::string mname = e[0].get<std::string>(), sname = e[1].get<std::string>();
        if (mname.size() > 31) return bad("model joint '" + mname + "': names are at most 31 characters");
        for (char c : mname)
            if (c <= 32 || c >= 127) return bad("model joint '" + mname + "': printable ASCII without spaces only");
        for (const std::string& o : out.model)
            if (o == mname) return bad("model joint '" + mname + "' named twice");
        for (const std::string& o : out.source)
            if (o == sname) return bad("source joint '" + sname + "' named twice");
        out.model.push_back(mname);
        out.source.push_back(sname);
    }
    auto model_joint = [&](const nlohmann::json& v, const std::string& key, std::string& name) -> prep_result {
        if (!v.is_string()) return bad(key + " must name model joints");
        name = v.get<std::string>();
        for (const std::string& o : out.model)
            if (o == name) return prep_result();
        return bad(key + " names '" + name + "', which is not a model joint");
    };
    const auto& c = d["contacts"];
    if (!c.is_array() || c.size() != 8) return bad("contacts must list 8 model joints");
    for (const auto& v : c) {
        std::string n;
        const prep_result r = model_joint(v, "contacts", n);
        if (!r) return r;
        out.contacts.push_back(n);
    }
    const auto& f = d["feet"];
    if (!f.is_array() || f.size() != 2 || !f[0].is_array() || f[0].size() != 4 || !f[1].is_array() || f[1].size() != 4)
        return bad("feet must be [[hip, knee, ankle, toe], [hip, knee, ankle, toe]]");
    for (std::size_t side = 0; side < 2; ++side) {
        std::array<std::string, 4> leg;
        for (std::size_t k = 0; k < 4; ++k) {
            const prep_result r = model_joint(f[side][k], "feet", leg[k]);
            if (!r) return r;
        }
        out.feet.push_back(leg);
    }
    if (d.contains("mirror") && !d["mirror"].is_null()) {
        const auto& m = d["mirror"];
        if (!m.is_object() || !m.contains("axis") || !m.contains("pairs") || !m["pairs"].is_array())
            return bad("mirror must be null or {\"axis\": 0, \"pairs\": [[left, right], ...]}");
        if (!m["axis"].is_number_integer() || m["axis"].get<long long>() != 0)
            return bad("mirror axis: the tools mirror across x = 0 only (axis 0)");
        for (const auto& p : m["pairs"]) {
            if (!p.is_array() || p.size() != 2) return bad("mirror pairs must be [left, right] pairs");
            std::string a, b;
            prep_result r = model_joint(p[0], "mirror", a);
            if (r) r = model_joint(p[1], "mirror", b);
            if (!r) return r;
            out.mirror_pairs.emplace_back(a, b);
        }
        out.has_mirror = true;
    }
    if (d.contains("untwist")) {
        if (!d["untwist"].is_array()) return bad("untwist must be a list of model joints");
        for (const auto& v : d["untwist"]) {
            std::string n;
            const prep_result r = model_joint(v, "untwist", n);
            if (!r) return r;
            out.untwist.push_back(n);
        }
    }
    return prep_result();
}

inline prep_result read_skeleton_map_file(const std::string& path, skeleton_map& out) {
    std::ifstream in(path, std::ios::binary);
    if (!in) return prep_fail("cannot open skeleton map " + path);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (text.size() > 65536) return prep_fail(path + ": larger than 65536 bytes");
    return parse_skeleton_map(text.data(), text.size(), out, path);
}

// The map a model's tools use: its SMAP section; for a blob without one whose SKEL names are the CMU map's
// model joints, the CMU map (the models made before SMAP). The model joints must be SKEL's names in order.
inline prep_result model_skeleton_map(const model& m, skeleton_map& out) {
    if (!m.has_skeleton()) return prep_fail("the model has no skeleton (SKEL)");
    const skeleton_view& s = m.skeleton();
    if (m.has_skeleton_map()) {
        const prep_result r = parse_skeleton_map(m.skeleton_map(), m.skeleton_map_size(), out, "the model's SMAP");
        if (!r) return r;
    } else {
        out = cmu_map();
        bool same = out.model.size() == s.num_joints;
        for (std::uint32_t j = 0; same && j < s.num_joints; ++j) same = out.model[j] == s.joint_name(j);
        if (!same) return prep_fail("the model has no skeleton map (SMAP) and its joints are not the CMU map's");
    }
    if (out.model.size() != s.num_joints)
        return prep_fail("the skeleton map names " + std::to_string(out.model.size()) + " joints, the model has " +
                         std::to_string(s.num_joints));
    for (std::uint32_t j = 0; j < s.num_joints; ++j)
        if (out.model[j] != s.joint_name(j))
            return prep_fail("the skeleton map's joint " + std::to_string(j) + " is '" + out.model[j] +
                             "', the model's is '" + s.joint_name(j) + "'");
    return prep_result();
}

// A user's map for their own BVH files (--skeleton-map): it must name the model's joints, in order; its
// source names, unit and up axis are what differ.
inline prep_result user_skeleton_map(const model& m, const std::string& path, skeleton_map& out) {
    prep_result r = read_skeleton_map_file(path, out);
    if (!r) return r;
    skeleton_map own;
    r = model_skeleton_map(m, own);
    if (!r) return r;
    if (out.model != own.model) return prep_fail(path + ": its model joints are not the model's (" + own.name + ")");
    return prep_result();
}

}  // namespace motion
}  // namespace nemf
