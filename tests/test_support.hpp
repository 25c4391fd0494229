// Test helpers: files into 64-aligned memory, the golden-output reader, fixture paths.
// Tests may do file I/O; the library never does.
#pragma once

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "nemf/memory.hpp"

namespace nemf_test {

#ifndef NEMF_SOURCE_DIR
#define NEMF_SOURCE_DIR "."
#endif
#ifndef NEMF_GOLDEN_DIR
#define NEMF_GOLDEN_DIR "."
#endif

inline std::string fixture_path(const char* name) { return std::string(NEMF_SOURCE_DIR) + "/tests/fixtures/" + name; }
inline std::string generated_path(const char* name) { return std::string(NEMF_GOLDEN_DIR) + "/" + name; }

// Bytes at a 64-aligned address (a blob must be at least 16-aligned; we test with 64).
class aligned_buffer {
public:
    aligned_buffer() = default;
    explicit aligned_buffer(std::size_t n) { resize(n); }
    void resize(std::size_t n) {
        storage_.assign(n + 64, 0);
        offset_ = nemf::align_padding(storage_.data());
        size_ = n;
    }
    unsigned char* data() { return storage_.data() + offset_; }
    const unsigned char* data() const { return storage_.data() + offset_; }
    std::size_t size() const { return size_; }
    bool empty() const { return size_ == 0; }

private:
    std::vector<unsigned char> storage_;
    std::size_t offset_ = 0;
    std::size_t size_ = 0;
};

inline bool read_file(const std::string& path, aligned_buffer& out) {
    std::FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) return false;
    std::fseek(f, 0, SEEK_END);
    const long n = std::ftell(f);
    std::fseek(f, 0, SEEK_SET);
    if (n <= 0) {
        std::fclose(f);
        return false;
    }
    out.resize(static_cast<std::size_t>(n));
    const std::size_t got = std::fread(out.data(), 1, out.size(), f);
    std::fclose(f);
    return got == out.size();
}

// Little-endian field access and section lookup, for tests that edit blobs.
inline std::uint32_t get_u32(const unsigned char* p) {
    std::uint32_t v;
    std::memcpy(&v, p, 4);
    return v;
}
inline std::uint64_t get_u64(const unsigned char* p) {
    std::uint64_t v;
    std::memcpy(&v, p, 8);
    return v;
}
inline void put_u32(unsigned char* p, std::uint32_t v) { std::memcpy(p, &v, 4); }
inline void put_u64(unsigned char* p, std::uint64_t v) { std::memcpy(p, &v, 8); }

// Offset of the section of a given kind, or 0 when absent.
inline std::uint64_t section_offset(const aligned_buffer& b, std::uint32_t kind) {
    const std::uint32_t n = get_u32(b.data() + 28);
    const std::uint64_t table = get_u64(b.data() + 32);
    for (std::uint32_t i = 0; i < n; ++i) {
        const unsigned char* e = b.data() + table + 32 * i;
        if (get_u32(e) == kind) return get_u64(e + 8);
    }
    return 0;
}

// Golden outputs written by nemf_tools.golden from the PyTorch reference (format "NMFG" v1).
struct golden_case {
    std::vector<float> z_l, z_g, t, local, global, positions;
};
struct golden {
    std::uint32_t z_l_size = 0, z_g_size = 0, local_out = 0, global_out = 0, joints = 0;
    std::vector<golden_case> cases;
};

class byte_reader {
public:
    byte_reader(const unsigned char* p, std::size_t n) : p_(p), n_(n) {}
    bool u32(std::uint32_t& v) { return raw(&v, 4); }
    bool floats(std::vector<float>& v, std::size_t count) {
        v.resize(count);
        return count == 0 || raw(v.data(), 4 * count);
    }
    bool at_end() const { return pos_ == n_; }

private:
    bool raw(void* dst, std::size_t k) {
        if (n_ - pos_ < k) return false;
        std::memcpy(dst, p_ + pos_, k);
        pos_ += k;
        return true;
    }
    const unsigned char* p_;
    std::size_t n_, pos_ = 0;
};

inline bool read_golden(const std::string& path, golden& g) {
    aligned_buffer b;
    if (!read_file(path, b)) return false;
    byte_reader r(b.data(), b.size());
    std::uint32_t magic = 0, version = 0, cases = 0;
    if (!r.u32(magic) || std::memcmp(&magic, "NMFG", 4) != 0 || !r.u32(version) || version != 1) return false;
    if (!r.u32(cases) || !r.u32(g.z_l_size) || !r.u32(g.z_g_size) || !r.u32(g.local_out) || !r.u32(g.global_out) ||
        !r.u32(g.joints))
        return false;
    g.cases.resize(cases);
    for (auto& c : g.cases) {
        std::uint32_t nt = 0;
        if (!r.floats(c.z_l, g.z_l_size) || !r.floats(c.z_g, g.z_g_size) || !r.u32(nt) || !r.floats(c.t, nt) ||
            !r.floats(c.local, std::size_t{nt} * g.local_out) || !r.floats(c.global, std::size_t{nt} * g.global_out) ||
            !r.floats(c.positions, std::size_t{nt} * g.joints * 3))
            return false;
    }
    return r.at_end();
}

}  // namespace nemf_test
