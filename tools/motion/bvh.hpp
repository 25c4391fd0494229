// nemf tools: BVH (Biovision hierarchy) reader and writer. Not part of the core headers (which
// have no file I/O): used by the tools and the tests, namespace nemf::motion.
//
// Reader: parses from a memory buffer; read_bvh_file() is a thin wrapper. Accepts any rotation
// channel order, position channels on any joint, several ROOTs, End Sites, LF / CRLF / lone-CR or
// mixed line endings, tabs, case-insensitive keywords and channel names. Every failure comes back
// as a bvh_result with the 1-based line number and a message: no exceptions, no abort. Memory is
// bounded by the input size (a hostile `Frames:` count never triggers a large allocation: values
// are stored as they are read) and by parse_options limits (joints, nesting, name length).
// Motion: one frame per line, exactly num_channels() numbers per frame, blank lines ignored.
//
// Writer: the same hierarchy (names, parents, offsets, channel layout, End Sites), frame time and
// values, printed locale-independently with `precision` significant digits (default 9): read ->
// write -> read gives back the same clip to within that printing precision.
#pragma once

#include <charconv>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

namespace nemf {
namespace motion {

enum class channel : std::uint8_t { x_position, y_position, z_position, x_rotation, y_rotation, z_rotation };

inline bool is_rotation(channel c) noexcept { return c >= channel::x_rotation; }
inline int channel_axis(channel c) noexcept { return static_cast<int>(c) % 3; }  // 0 x, 1 y, 2 z
inline const char* channel_name(channel c) noexcept {
    static const char* const names[6] = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"};
    return names[static_cast<int>(c)];
}

struct bvh_joint {
    std::string name;
    int parent = -1;                 // index into bvh_clip::joints, -1 for a ROOT
    double offset[3] = {0, 0, 0};
    std::vector<channel> channels;   // in file order
    std::size_t first_channel = 0;   // column of channels[0] in a motion row
    bool has_end_site = false;
    double end_site[3] = {0, 0, 0};  // End Site OFFSET (one End Site per joint is kept; see reader)
};

struct bvh_clip {
    std::vector<bvh_joint> joints;  // file (depth-first) order: parent index < child index
    double frame_time = 0.0;        // seconds
    std::size_t num_frames = 0;
    std::vector<double> motion;     // num_frames x num_channels(), row-major

    std::size_t num_channels() const noexcept {
        return joints.empty() ? 0 : joints.back().first_channel + joints.back().channels.size();
    }
    const double* frame(std::size_t i) const noexcept { return motion.data() + i * num_channels(); }
    double* frame(std::size_t i) noexcept { return motion.data() + i * num_channels(); }
    int find(std::string_view name) const noexcept {
        for (std::size_t j = 0; j < joints.size(); ++j)
            if (joints[j].name == name) return static_cast<int>(j);
        return -1;
    }
};

struct bvh_result {
    bool ok = true;
    std::size_t line = 0;  // 1-based line of the problem (0: not tied to a line)
    std::string message;   // "line N: ..." when line != 0
    explicit operator bool() const noexcept { return ok; }
};

struct parse_options {
    std::size_t max_joints = 4096;
    std::size_t max_depth = 512;
    std::size_t max_name_length = 256;
};

namespace impl {

inline bool ieq(std::string_view a, std::string_view b) noexcept {
    if (a.size() != b.size()) return false;
    for (std::size_t i = 0; i < a.size(); ++i) {
        char x = a[i], y = b[i];
        if (x >= 'A' && x <= 'Z') x = static_cast<char>(x - 'A' + 'a');
        if (y >= 'A' && y <= 'Z') y = static_cast<char>(y - 'A' + 'a');
        if (x != y) return false;
    }
    return true;
}

inline bool parse_double(std::string_view s, double& v) noexcept {
    if (!s.empty() && s[0] == '+') s.remove_prefix(1);
    if (s.empty() || s[0] == '+') return false;
    const char* b = s.data();
    const char* e = b + s.size();
    // from_chars accepts "inf"/"nan": rejected below; BVH values must be finite.
    const auto r = std::from_chars(b, e, v, std::chars_format::general);
    if (r.ec != std::errc() || r.ptr != e) return false;
    return v == v && v - v == 0.0;
}

inline bool parse_size(std::string_view s, std::size_t& v) noexcept {
    if (s.empty()) return false;
    unsigned long long x = 0;
    const auto r = std::from_chars(s.data(), s.data() + s.size(), x, 10);
    if (r.ec != std::errc() || r.ptr != s.data() + s.size()) return false;
    if (x > static_cast<unsigned long long>(SIZE_MAX)) return false;
    v = static_cast<std::size_t>(x);
    return true;
}

// Whitespace-separated tokens with line tracking; "\r\n", "\n" and a lone "\r" each end a line.
class lexer {
public:
    lexer(const char* data, std::size_t size) : p_(data), end_(data + size) {}

    // Next token, skipping whitespace and line ends; empty at the end of the input.
    std::string_view next() noexcept {
        skip(false);
        return take();
    }
    // Next token on the current line only; empty (and stops before the line end) if none.
    std::string_view next_on_line() noexcept {
        skip(true);
        if (p_ < end_ && (*p_ == '\n' || *p_ == '\r')) return {};
        return take();
    }
    // Consumes the rest of the current line end (after next_on_line returned empty).
    void end_line() noexcept {
        skip(true);
        newline();
    }
    bool at_end() noexcept {
        skip(false);
        return p_ >= end_;
    }
    std::size_t line() const noexcept { return line_; }
    std::size_t remaining() const noexcept { return static_cast<std::size_t>(end_ - p_); }

private:
    static bool space(char c) noexcept { return c == ' ' || c == '\t' || c == '\f' || c == '\v' || c == '\0'; }
    void newline() noexcept {
        if (p_ >= end_) return;
        if (*p_ == '\r') {
            ++p_;
            if (p_ < end_ && *p_ == '\n') ++p_;
            ++line_;
        } else if (*p_ == '\n') {
            ++p_;
            ++line_;
        }
    }
    void skip(bool stop_at_line_end) noexcept {
        while (p_ < end_) {
            if (space(*p_)) {
                ++p_;
            } else if (*p_ == '\n' || *p_ == '\r') {
                if (stop_at_line_end) return;
                newline();
            } else {
                return;
            }
        }
    }
    std::string_view take() noexcept {
        const char* b = p_;
        while (p_ < end_ && !space(*p_) && *p_ != '\n' && *p_ != '\r') ++p_;
        return std::string_view(b, static_cast<std::size_t>(p_ - b));
    }
    const char* p_;
    const char* end_;
    std::size_t line_ = 1;
};

inline std::string printable(std::string_view t) {
    std::string s;
    const std::size_t n = t.size() < 40 ? t.size() : 40;
    for (std::size_t i = 0; i < n; ++i) {
        const unsigned char c = static_cast<unsigned char>(t[i]);
        if (c >= 0x20 && c < 0x7f) {
            s += static_cast<char>(c);
        } else {
            char buf[8];
            std::snprintf(buf, sizeof buf, "\\x%02x", c);
            s += buf;
        }
    }
    if (t.size() > n) s += "...";
    return s;
}

inline bvh_result error_at(std::size_t line, const std::string& what) {
    bvh_result r;
    r.ok = false;
    r.line = line;
    r.message = "line " + std::to_string(line) + ": " + what;
    return r;
}

inline std::string got(std::string_view t) { return t.empty() ? std::string("end of file") : "'" + printable(t) + "'"; }

inline bool channel_from_name(std::string_view t, channel& c) noexcept {
    static const char* const names[6] = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"};
    for (int i = 0; i < 6; ++i)
        if (ieq(t, names[i])) {
            c = static_cast<channel>(i);
            return true;
        }
    return false;
}

}  // namespace impl

// Parses a whole BVH file held in memory. On failure `out` is left in an unspecified but valid state.
inline bvh_result parse_bvh(const char* data, std::size_t size, bvh_clip& out, const parse_options& opt = {}) {
    using impl::error_at;
    using impl::got;
    using impl::ieq;
    out = bvh_clip();
    impl::lexer lx(data, size);
    std::string_view t = lx.next();
    if (!ieq(t, "HIERARCHY")) return error_at(lx.line(), "expected HIERARCHY, got " + got(t));

    // Iterative recursive-descent over the hierarchy: the stack holds the open joints (-2 marks an
    // open End Site), so nesting depth is limited by max_depth, not by the C++ stack.
    std::vector<int> stack;
    std::size_t channels_total = 0;
    t = lx.next();
    for (;;) {
        if (stack.empty()) {
            if (ieq(t, "MOTION")) break;
            if (!ieq(t, "ROOT")) return error_at(lx.line(), "expected ROOT or MOTION, got " + got(t));
        }
        if (ieq(t, "ROOT") || ieq(t, "JOINT")) {
            if (!stack.empty() && stack.back() == -2) return error_at(lx.line(), "a joint inside an End Site");
            if (!stack.empty() && ieq(t, "ROOT")) return error_at(lx.line(), "ROOT inside a joint (use JOINT)");
            if (stack.size() >= opt.max_depth) return error_at(lx.line(), "hierarchy nested too deeply");
            if (out.joints.size() >= opt.max_joints) return error_at(lx.line(), "too many joints");
            const std::size_t name_line = lx.line();
            std::string_view name = lx.next_on_line();
            if (name.empty() || name == "{") return error_at(name_line, "joint without a name");
            if (name.size() > opt.max_name_length) return error_at(name_line, "joint name too long");
            if (out.find(name) >= 0) return error_at(name_line, "duplicate joint name '" + impl::printable(name) + "'");
            bvh_joint j;
            j.name = std::string(name);
            j.parent = stack.empty() ? -1 : stack.back();
            j.first_channel = channels_total;
            t = lx.next();
            if (t != "{") return error_at(lx.line(), "expected '{' after joint '" + impl::printable(name) + "', got " + got(t));
            t = lx.next();
            if (!ieq(t, "OFFSET")) return error_at(lx.line(), "expected OFFSET, got " + got(t));
            for (double& v : j.offset) {
                t = lx.next();
                if (!impl::parse_double(t, v)) return error_at(lx.line(), "bad OFFSET value " + got(t));
            }
            t = lx.next();
            if (ieq(t, "CHANNELS")) {
                t = lx.next();
                std::size_t n = 0;
                if (!impl::parse_size(t, n) || n > 6) return error_at(lx.line(), "bad CHANNELS count " + got(t) + " (0 to 6)");
                for (std::size_t k = 0; k < n; ++k) {
                    t = lx.next();
                    channel c;
                    if (!impl::channel_from_name(t, c)) return error_at(lx.line(), "unknown channel " + got(t));
                    for (channel e : j.channels)
                        if (e == c) return error_at(lx.line(), "repeated channel " + got(t));
                    j.channels.push_back(c);
                }
                channels_total += n;
                t = lx.next();
            }
            out.joints.push_back(std::move(j));
            stack.push_back(static_cast<int>(out.joints.size() - 1));
            continue;  // t: the first token of the body after OFFSET/CHANNELS
        }
        if (stack.empty()) return error_at(lx.line(), "unexpected " + got(t));
        if (ieq(t, "End")) {
            if (stack.back() == -2) return error_at(lx.line(), "End Site inside an End Site");
            t = lx.next();
            if (!ieq(t, "Site")) return error_at(lx.line(), "expected 'Site' after 'End', got " + got(t));
            t = lx.next();
            if (t != "{") return error_at(lx.line(), "expected '{' after End Site, got " + got(t));
            t = lx.next();
            if (!ieq(t, "OFFSET")) return error_at(lx.line(), "expected OFFSET in End Site, got " + got(t));
            bvh_joint& j = out.joints[static_cast<std::size_t>(stack.back())];
            double e[3];
            for (double& v : e) {
                t = lx.next();
                if (!impl::parse_double(t, v)) return error_at(lx.line(), "bad End Site OFFSET value " + got(t));
            }
            if (!j.has_end_site) {  // a second End Site under one joint is accepted, not kept
                j.has_end_site = true;
                for (int k = 0; k < 3; ++k) j.end_site[k] = e[k];
            }
            stack.push_back(-2);
            t = lx.next();
            continue;
        }
        if (t == "}") {
            stack.pop_back();
            t = lx.next();
            continue;
        }
        if (ieq(t, "OFFSET") || ieq(t, "CHANNELS"))
            return error_at(lx.line(), "repeated or misplaced " + got(t) + " (OFFSET then CHANNELS, once, at the start of a joint)");
        return error_at(lx.line(), "expected JOINT, End Site or '}', got " + got(t));
    }
    if (out.joints.empty()) return error_at(lx.line(), "no joints before MOTION");

    // MOTION: "Frames: N" (or "Frames:N") and "Frame Time: dt".
    const std::size_t motion_line = lx.line();
    t = lx.next();
    std::string_view count;
    if (ieq(t, "Frames:")) {
        count = lx.next();
    } else if (t.size() > 7 && ieq(t.substr(0, 7), "Frames:")) {
        count = t.substr(7);
    } else {
        return error_at(lx.line(), "expected 'Frames:', got " + got(t));
    }
    std::size_t frames = 0;
    const std::size_t frames_line = lx.line();
    if (!impl::parse_size(count, frames)) return error_at(frames_line, "bad frame count " + got(count));
    t = lx.next();
    if (!ieq(t, "Frame")) return error_at(lx.line(), "expected 'Frame Time:', got " + got(t));
    t = lx.next();
    std::string_view ft;
    if (ieq(t, "Time:")) {
        ft = lx.next();
    } else if (t.size() > 5 && ieq(t.substr(0, 5), "Time:")) {
        ft = t.substr(5);
    } else {
        return error_at(lx.line(), "expected 'Time:', got " + got(t));
    }
    if (!impl::parse_double(ft, out.frame_time) || out.frame_time < 0.0)
        return error_at(lx.line(), "bad frame time " + got(ft));
    const std::size_t nc = channels_total;
    if (frames > 0 && nc == 0) return error_at(motion_line, "frames given but the hierarchy has no channels");
    // Never trust the count for allocation: each value takes at least two bytes of input.
    if (nc > 0 && frames > lx.remaining() / (2 * nc) + 1)
        return error_at(frames_line, "Frames: " + std::to_string(frames) + " is more than the file can hold");
    out.num_frames = frames;
    out.motion.reserve(frames * nc);

    std::string_view v = lx.next_on_line();
    if (!v.empty()) return error_at(lx.line(), "unexpected " + got(v) + " after the frame time");
    for (std::size_t f = 0; f < frames; ++f) {
        // Skip blank lines, then read one line of exactly nc values.
        for (;;) {
            if (lx.remaining() == 0) return error_at(lx.line(), "end of file after " + std::to_string(f) + " of " + std::to_string(frames) + " frames");
            lx.end_line();
            v = lx.next_on_line();
            if (!v.empty()) break;
        }
        const std::size_t frame_line = lx.line();
        std::size_t k = 0;
        while (!v.empty()) {
            if (k == nc) return error_at(frame_line, "frame " + std::to_string(f) + " has more than " + std::to_string(nc) + " values");
            double x;
            if (!impl::parse_double(v, x)) return error_at(frame_line, "bad motion value " + got(v));
            out.motion.push_back(x);
            ++k;
            v = lx.next_on_line();
        }
        if (k != nc)
            return error_at(frame_line, "frame " + std::to_string(f) + " has " + std::to_string(k) + " values, expected " + std::to_string(nc));
    }
    if (!lx.at_end()) return error_at(lx.line(), "more motion data than 'Frames: " + std::to_string(frames) + "'");
    return bvh_result();
}

inline bvh_result parse_bvh(std::string_view text, bvh_clip& out, const parse_options& opt = {}) {
    return parse_bvh(text.data(), text.size(), out, opt);
}

// Reads a whole file into memory and parses it.
inline bvh_result read_bvh_file(const std::string& path, bvh_clip& out, const parse_options& opt = {}) {
    bvh_result r;
    std::FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) {
        r.ok = false;
        r.message = "cannot open " + path;
        return r;
    }
    std::string bytes;
    char buf[1 << 16];
    std::size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) bytes.append(buf, n);
    const bool err = std::ferror(f) != 0;
    std::fclose(f);
    if (err) {
        r.ok = false;
        r.message = "cannot read " + path;
        return r;
    }
    r = parse_bvh(bytes.data(), bytes.size(), out, opt);
    if (!r.ok) r.message = path + ": " + r.message;
    return r;
}

struct write_options {
    int precision = 9;          // significant digits of offsets and motion values
    const char* newline = "\n";
};

namespace impl {
inline void put_number(std::string& s, double v, int precision) {
    char buf[64];
    const auto r = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::general, precision);
    s.append(buf, r.ec == std::errc() ? static_cast<std::size_t>(r.ptr - buf) : 0);
}
}  // namespace impl

// Checks that the clip is consistent (parents before children, channel columns contiguous, motion
// size = frames x channels, finite values) and appends the BVH text to `out`.
inline bvh_result write_bvh(const bvh_clip& clip, std::string& out, const write_options& opt = {}) {
    bvh_result r;
    auto fail = [&r](const std::string& m) {
        r.ok = false;
        r.message = m;
        return r;
    };
    std::size_t col = 0;
    for (std::size_t j = 0; j < clip.joints.size(); ++j) {
        const bvh_joint& jt = clip.joints[j];
        if (jt.parent >= static_cast<int>(j) || jt.parent < -1) return fail("joint " + jt.name + ": parent must come first");
        if (j == 0 && jt.parent != -1) return fail("the first joint must be a root");
        if (jt.first_channel != col || jt.channels.size() > 6) return fail("joint " + jt.name + ": bad channel layout");
        if (jt.name.empty()) return fail("a joint without a name");
        for (char c : jt.name)
            if (c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '{' || c == '}') return fail("joint name with whitespace or braces");
        col += jt.channels.size();
    }
    if (clip.joints.empty()) return fail("no joints");
    if (clip.motion.size() != clip.num_frames * col) return fail("motion size is not frames x channels");
    if (!(clip.frame_time >= 0.0)) return fail("bad frame time");
    const char* nl = opt.newline;
    out += "HIERARCHY";
    out += nl;
    std::vector<int> open;  // joints whose '{' is open
    auto indent = [&out](std::size_t d) { out.append(d, '\t'); };
    auto offset_line = [&](std::size_t d, const double* v) {
        indent(d);
        out += "OFFSET";
        for (int k = 0; k < 3; ++k) {
            out += ' ';
            impl::put_number(out, v[k], opt.precision);
        }
        out += nl;
    };
    auto close_to = [&](int parent) {
        while (!open.empty() && open.back() != parent) {
            const int j = open.back();
            const bvh_joint& jt = clip.joints[static_cast<std::size_t>(j)];
            if (jt.has_end_site) {
                indent(open.size());
                out += "End Site";
                out += nl;
                indent(open.size());
                out += "{";
                out += nl;
                offset_line(open.size() + 1, jt.end_site);
                indent(open.size());
                out += "}";
                out += nl;
            }
            open.pop_back();
            indent(open.size());
            out += "}";
            out += nl;
        }
    };
    for (std::size_t j = 0; j < clip.joints.size(); ++j) {
        const bvh_joint& jt = clip.joints[j];
        close_to(jt.parent);
        if (jt.parent >= 0 && open.empty()) return fail("joint " + jt.name + ": parent is not an ancestor in order");
        indent(open.size());
        out += jt.parent < 0 ? "ROOT " : "JOINT ";
        out += jt.name;
        out += nl;
        indent(open.size());
        out += "{";
        out += nl;
        offset_line(open.size() + 1, jt.offset);
        if (!jt.channels.empty()) {
            indent(open.size() + 1);
            out += "CHANNELS " + std::to_string(jt.channels.size());
            for (channel c : jt.channels) {
                out += ' ';
                out += channel_name(c);
            }
            out += nl;
        }
        open.push_back(static_cast<int>(j));
    }
    close_to(-1);
    out += "MOTION";
    out += nl;
    out += "Frames: " + std::to_string(clip.num_frames);
    out += nl;
    out += "Frame Time: ";
    impl::put_number(out, clip.frame_time, opt.precision);
    out += nl;
    for (std::size_t f = 0; f < clip.num_frames; ++f) {
        const double* row = clip.motion.data() + f * col;
        for (std::size_t k = 0; k < col; ++k) {
            if (k) out += ' ';
            impl::put_number(out, row[k], opt.precision);
        }
        out += nl;
    }
    return r;
}

inline bvh_result write_bvh_file(const bvh_clip& clip, const std::string& path, const write_options& opt = {}) {
    std::string text;
    bvh_result r = write_bvh(clip, text, opt);
    if (!r.ok) return r;
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) {
        r.ok = false;
        r.message = "cannot create " + path;
        return r;
    }
    const bool good = std::fwrite(text.data(), 1, text.size(), f) == text.size();
    if (std::fclose(f) != 0 || !good) {
        r.ok = false;
        r.message = "cannot write " + path;
    }
    return r;
}

}  // namespace motion
}  // namespace nemf
