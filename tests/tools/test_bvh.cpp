// Tests of tools/motion/bvh.hpp: parsing (line endings, tabs, channel orders, position channels,
// End Sites), errors with line numbers, hostile frame counts, round trips, and every shared clip.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <system_error>
#include <vector>

#include "motion/bvh.hpp"

namespace mo = nemf::motion;

#ifndef NEMF_SHARED_DIR
#define NEMF_SHARED_DIR "../shared"
#endif

namespace {

const char* const tiny =
    "HIERARCHY\n"
    "ROOT Hips\n"
    "{\n"
    "\tOFFSET 0 0 0\n"
    "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n"
    "\tJOINT Chest\n"
    "\t{\n"
    "\t\tOFFSET 0 5.5 -0.25\n"
    "\t\tCHANNELS 3 Xrotation Zrotation Yrotation\n"
    "\t\tEnd Site\n"
    "\t\t{\n"
    "\t\t\tOFFSET 0 2 0\n"
    "\t\t}\n"
    "\t}\n"
    "\tJOINT Leg\n"
    "\t{\n"
    "\t\tOFFSET 1 -3 0\n"
    "\t\tCHANNELS 4 Yrotation Xposition Xrotation Zposition\n"
    "\t\tEnd Site\n"
    "\t\t{\n"
    "\t\t\tOFFSET 0 -4 .5\n"
    "\t\t}\n"
    "\t}\n"
    "}\n"
    "MOTION\n"
    "Frames: 2\n"
    "Frame Time: .0083333\n"
    "1 2 3 10 20 30 -1 -2 -3 4 5 6 7\n"
    "1.5 2.5 3.5 11 21 31 -1.5 -2.5 -3.5 4.5 5.5 6.5 7.5e-3\n";

std::string replace_all(std::string s, const std::string& from, const std::string& to) {
    std::string out;
    std::size_t i = 0, j;
    while ((j = s.find(from, i)) != std::string::npos) {
        out += s.substr(i, j - i) + to;
        i = j + from.size();
    }
    return out + s.substr(i);
}

void check_tiny(const mo::bvh_clip& c) {
    REQUIRE(c.joints.size() == 3);
    CHECK(c.joints[0].name == "Hips");
    CHECK(c.joints[1].name == "Chest");
    CHECK(c.joints[2].name == "Leg");
    CHECK(c.joints[0].parent == -1);
    CHECK(c.joints[1].parent == 0);
    CHECK(c.joints[2].parent == 0);
    CHECK(c.joints[1].offset[1] == 5.5);
    CHECK(c.joints[1].offset[2] == -0.25);
    CHECK(c.joints[1].has_end_site);
    CHECK(c.joints[1].end_site[1] == 2.0);
    CHECK(c.joints[2].end_site[2] == 0.5);
    CHECK(!c.joints[0].has_end_site);
    REQUIRE(c.joints[2].channels.size() == 4);
    CHECK(c.joints[2].channels[0] == mo::channel::y_rotation);
    CHECK(c.joints[2].channels[1] == mo::channel::x_position);
    CHECK(c.joints[2].channels[3] == mo::channel::z_position);
    CHECK(c.joints[1].channels[1] == mo::channel::z_rotation);
    CHECK(c.joints[2].first_channel == 9);
    CHECK(c.num_channels() == 13);
    CHECK(c.num_frames == 2);
    CHECK(c.frame_time == 0.0083333);
    REQUIRE(c.motion.size() == 26);
    CHECK(c.frame(1)[0] == 1.5);
    CHECK(c.frame(1)[12] == 7.5e-3);
    CHECK(c.frame(0)[6] == -1.0);
}

mo::bvh_result parse(const std::string& s, mo::bvh_clip& c) { return mo::parse_bvh(s.data(), s.size(), c); }

bool same_clip(const mo::bvh_clip& a, const mo::bvh_clip& b, double rel) {
    auto close = [rel](double x, double y) { return std::fabs(x - y) <= rel * (1.0 + std::fabs(x)); };
    if (a.joints.size() != b.joints.size() || a.num_frames != b.num_frames || a.motion.size() != b.motion.size())
        return false;
    if (!close(a.frame_time, b.frame_time)) return false;
    for (std::size_t j = 0; j < a.joints.size(); ++j) {
        const mo::bvh_joint &x = a.joints[j], &y = b.joints[j];
        if (x.name != y.name || x.parent != y.parent || x.channels != y.channels || x.first_channel != y.first_channel ||
            x.has_end_site != y.has_end_site)
            return false;
        for (int k = 0; k < 3; ++k)
            if (!close(x.offset[k], y.offset[k]) || !close(x.end_site[k], y.end_site[k])) return false;
    }
    for (std::size_t i = 0; i < a.motion.size(); ++i)
        if (!close(a.motion[i], b.motion[i])) return false;
    return true;
}

bool shared_present() {
    std::error_code ec;
    return std::filesystem::is_directory(std::string(NEMF_SHARED_DIR) + "/data/mocap/cmu_mb", ec);
}

std::vector<std::string> bvh_files(const std::string& dir) {
    std::vector<std::string> out;
    std::error_code ec;
    for (std::filesystem::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec))
        if (it->path().extension() == ".bvh") out.push_back(it->path().string());
    std::sort(out.begin(), out.end());
    return out;
}

}  // namespace

TEST_CASE("a hand-written clip: hierarchy, channel orders, position channels on a child, End Sites") {
    mo::bvh_clip c;
    const mo::bvh_result r = parse(tiny, c);
    INFO(r.message);
    REQUIRE(r.ok);
    check_tiny(c);
    CHECK(c.find("Leg") == 2);
    CHECK(c.find("Nope") == -1);
}

TEST_CASE("CRLF, lone CR, mixed line endings, tabs and spaces, keyword case all parse the same") {
    const std::string lf = tiny;
    std::string mixed;  // alternate CRLF and LF lines
    int n = 0;
    for (char ch : lf) {
        if (ch == '\n' && (n++ % 2 == 0)) mixed += '\r';
        mixed += ch;
    }
    const std::vector<std::string> variants = {
        replace_all(lf, "\n", "\r\n"), replace_all(lf, "\n", "\r"), mixed, replace_all(lf, "\t", "  \t "),
        replace_all(replace_all(lf, "OFFSET", "offset"), "Xrotation", "XROTATION"),
        replace_all(lf, "Frames: 2", "Frames:\t2"), replace_all(lf, "Frames: 2", "Frames:2"),
        lf + "\n\n   \r\n",  // trailing blank lines
        replace_all(lf, "Frame Time: .0083333\n", "Frame Time: .0083333\n\n"),
    };
    for (const std::string& v : variants) {
        mo::bvh_clip c;
        const mo::bvh_result r = parse(v, c);
        INFO(r.message);
        REQUIRE(r.ok);
        check_tiny(c);
    }
}

TEST_CASE("malformed files: an error with the right line number, never a crash") {
    struct bad {
        std::string text;
        std::size_t line;
        const char* contains;
    };
    const std::string lf = tiny;
    const std::vector<bad> cases = {
        {"", 1, "HIERARCHY"},
        {"HIERARCHY\n", 2, "ROOT"},
        {"HIERARCHY\nJOINT A\n{\n", 2, "ROOT"},
        {replace_all(lf, "OFFSET 0 5.5 -0.25", "OFFSET 0 5.5"), 9, "OFFSET"},
        {replace_all(lf, "OFFSET 0 5.5 -0.25", "OFFSET 0 x5 1"), 8, "bad OFFSET"},
        {replace_all(lf, "CHANNELS 3 Xrotation", "CHANNELS 3 Wrotation"), 9, "unknown channel"},
        {replace_all(lf, "CHANNELS 3 Xrotation Zrotation", "CHANNELS 3 Xrotation Xrotation"), 9, "repeated channel"},
        {replace_all(lf, "CHANNELS 3 Xrotation", "CHANNELS 7 Xrotation"), 9, "CHANNELS count"},
        {replace_all(lf, "CHANNELS 3 Xrotation", "CHANNELS -1 Xrotation"), 9, "CHANNELS count"},
        {replace_all(lf, "\tJOINT Chest\n\t{", "\tJOINT Chest\n\t("), 7, "'{'"},
        {replace_all(lf, "JOINT Leg", "JOINT Chest"), 15, "duplicate"},
        {replace_all(lf, "\t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0 2 0", "\t\tEnd Site\n\t\t{\n\t\t\tJOINT X"), 12, "OFFSET"},
        {replace_all(lf, "Frames: 2", "Frames: two"), 26, "frame count"},
        {replace_all(lf, "Frames: 2", "Frames: 3"), 30, "2 of 3 frames"},
        {replace_all(lf, "Frames: 2", "Frames: 1"), 29, "more motion data"},
        {replace_all(lf, " 7\n", " 7 8\n"), 28, "more than 13 values"},
        {replace_all(lf, " 7\n", "\n"), 28, "has 12 values, expected 13"},
        {replace_all(lf, " 7\n", " nan\n"), 28, "bad motion value"},
        {replace_all(lf, " 7\n", " inf\n"), 28, "bad motion value"},
        {replace_all(lf, " 7\n", " 1e999\n"), 28, "bad motion value"},
        {replace_all(lf, " 7\n", " 7,5\n"), 28, "bad motion value"},
        {replace_all(lf, "Frame Time: .0083333", "Frame Time: -1"), 27, "frame time"},
        {replace_all(lf, "Frame Time:", "Frame Rate:"), 27, "Time:"},
        {lf.substr(0, lf.find("MOTION")), 25, "MOTION"},  // unclosed root: end of file
        {replace_all(lf, "}\nMOTION", "}\n}\nMOTION"), 25, "ROOT or MOTION"},
        {replace_all(replace_all(lf, "\n", "\r\n"), "Frames: 2", "Frames: 3"), 30, "2 of 3 frames"},
    };
    for (const bad& b : cases) {
        mo::bvh_clip c;
        const mo::bvh_result r = parse(b.text, c);
        INFO(b.contains);
        INFO(r.message);
        CHECK(!r.ok);
        CHECK(r.line == b.line);
        CHECK(r.message.find(b.contains) != std::string::npos);
        CHECK(r.message.rfind("line " + std::to_string(b.line) + ": ", 0) == 0);
    }
}

TEST_CASE("hostile frame counts are refused before any allocation") {
    const std::string lf = tiny;
    for (const char* n : {"Frames: 1000000000", "Frames: 18446744073709551615", "Frames: 99999999999999999999999"}) {
        mo::bvh_clip c;
        const mo::bvh_result r = parse(replace_all(lf, "Frames: 2", n), c);
        INFO(r.message);
        CHECK(!r.ok);
        CHECK(r.line == 26);
        CHECK(c.motion.capacity() < 1000);
    }
    // Frames but no channels at all.
    mo::bvh_clip c;
    const mo::bvh_result r = parse("HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\n}\nMOTION\nFrames: 1000000\nFrame Time: 0.1\n", c);
    CHECK(!r.ok);
    CHECK(r.message.find("no channels") != std::string::npos);
    // Deep nesting is refused, not recursed into.
    std::string deep = "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\n";
    for (int i = 0; i < 600; ++i) deep += "JOINT J" + std::to_string(i) + "\n{\nOFFSET 0 0 0\n";
    mo::bvh_clip d;
    const mo::bvh_result rd = parse(deep, d);
    CHECK(!rd.ok);
    CHECK(rd.message.find("nested too deeply") != std::string::npos);
}

TEST_CASE("round trip: read -> write -> read gives the same clip within printing precision") {
    mo::bvh_clip a, b;
    REQUIRE(parse(tiny, a).ok);
    for (int precision : {6, 9, 17}) {
        std::string text;
        mo::write_options o;
        o.precision = precision;
        REQUIRE(mo::write_bvh(a, text, o).ok);
        const mo::bvh_result r = parse(text, b);
        INFO(r.message);
        REQUIRE(r.ok);
        CHECK(same_clip(a, b, precision == 17 ? 0.0 : std::pow(10.0, 1 - precision)));
    }
    // CRLF output parses too; an inconsistent clip is refused by the writer.
    std::string text;
    mo::write_options crlf;
    crlf.newline = "\r\n";
    REQUIRE(mo::write_bvh(a, text, crlf).ok);
    REQUIRE(parse(text, b).ok);
    CHECK(same_clip(a, b, 1e-8));
    a.motion.pop_back();
    text.clear();
    CHECK(!mo::write_bvh(a, text).ok);
}

TEST_CASE("every shared clip parses (cmu_mb and both alt_skeletons); some round-trip") {
    if (!shared_present()) {
        MESSAGE("skipped: no " NEMF_SHARED_DIR "/data/mocap (set NEMF_SHARED_DIR)");
        return;
    }
    const std::string root = std::string(NEMF_SHARED_DIR) + "/data/mocap/";
    const std::vector<std::string> cmu = bvh_files(root + "cmu_mb");
    CHECK(cmu.size() == 78);
    std::size_t frames = 0;
    for (const std::string& f : cmu) {
        mo::bvh_clip c;
        const mo::bvh_result r = mo::read_bvh_file(f, c);
        INFO(r.message);
        REQUIRE(r.ok);
        CHECK(c.joints.size() == 31);
        CHECK(c.num_channels() == 96);
        CHECK(c.frame_time == 0.0083333);
        CHECK(c.joints[0].name == "Hips");
        CHECK(c.joints[0].channels.size() == 6);
        frames += c.num_frames;
    }
    CHECK(frames == 111255 + cmu.size());  // the data README's capture frames, plus one T-pose frame 0 per clip
    MESSAGE("cmu_mb: " << cmu.size() << " clips, " << frames << " frames");

    mo::bvh_clip a;
    mo::bvh_result r = mo::read_bvh_file(root + "alt_skeletons/131_03.bvh", a);  // mixed CRLF / LF
    INFO(r.message);
    REQUIRE(r.ok);
    CHECK(a.joints.size() == 31);
    CHECK(a.num_channels() == 96);
    CHECK(a.num_frames == 1102);
    mo::bvh_clip d;
    r = mo::read_bvh_file(root + "alt_skeletons/13_11.bvh", d);  // Poser naming, Z X Y order, tab after Frames:
    INFO(r.message);
    REQUIRE(r.ok);
    CHECK(d.joints.size() == 43);
    CHECK(d.num_channels() == 132);
    CHECK(d.num_frames == 416);
    REQUIRE(d.joints[1].channels.size() == 3);
    CHECK(d.joints[1].channels[0] == mo::channel::z_rotation);
    CHECK(d.joints[1].channels[1] == mo::channel::x_rotation);
    CHECK(d.joints[1].channels[2] == mo::channel::y_rotation);

    std::vector<const mo::bvh_clip*> clips = {&a, &d};
    mo::bvh_clip c0, c1;
    REQUIRE(mo::read_bvh_file(cmu.front(), c0).ok);
    REQUIRE(mo::read_bvh_file(root + "cmu_mb/09_01.bvh", c1).ok);
    clips.push_back(&c0);
    clips.push_back(&c1);
    for (const mo::bvh_clip* c : clips) {
        for (int precision : {9, 17}) {
            std::string text;
            mo::write_options o;
            o.precision = precision;
            REQUIRE(mo::write_bvh(*c, text, o).ok);
            mo::bvh_clip back;
            REQUIRE(parse(text, back).ok);
            CHECK(same_clip(*c, back, precision == 17 ? 0.0 : 1e-8));
        }
    }
    // File writer and reader.
    const std::string tmp = std::string(NEMF_GOLDEN_DIR) + "/test_bvh_roundtrip.bvh";
    std::error_code ec;
    std::filesystem::create_directories(NEMF_GOLDEN_DIR, ec);
    REQUIRE(mo::write_bvh_file(d, tmp).ok);
    mo::bvh_clip back;
    REQUIRE(mo::read_bvh_file(tmp, back).ok);
    CHECK(same_clip(d, back, 1e-8));
    std::remove(tmp.c_str());
}

TEST_CASE("read_bvh_file on a missing file is an error, not a crash") {
    mo::bvh_clip c;
    const mo::bvh_result r = mo::read_bvh_file("/nonexistent/nope.bvh", c);
    CHECK(!r.ok);
    CHECK(r.message.find("cannot open") != std::string::npos);
}
