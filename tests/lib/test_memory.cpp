// Tests of include/nemf/memory.hpp (sizes and alignment of workspaces) and nemf::make_error.
#include <doctest/doctest.h>

#include <cstdint>
#include <cstring>

#include "nemf/error.hpp"
#include "nemf/memory.hpp"

TEST_CASE("round_up and round_floats give the next multiple") {
    static_assert(nemf::round_up(0, 16) == 0 && nemf::round_up(1, 16) == 16 && nemf::round_up(16, 16) == 16, "");
    static_assert(nemf::round_up(17, 16) == 32 && nemf::round_up(5, 3) == 6 && nemf::round_up(7, 1) == 7, "");
    static_assert(nemf::round_floats(1) * sizeof(float) == nemf::cache_line_bytes, "16 floats are one line");
    for (std::size_t n = 0; n < 100; ++n) {
        const std::size_t r = nemf::round_floats(n);
        CHECK(r % 16 == 0);
        CHECK(r >= n);
        CHECK(r < n + 16);
    }
}

TEST_CASE("align_padding, align_up and is_aligned agree at every offset of a line") {
    alignas(64) unsigned char buf[256] = {};
    for (std::size_t off = 0; off < 128; ++off) {
        unsigned char* p = buf + off;
        const std::size_t pad = nemf::align_padding(p);
        CHECK(pad == (64 - off % 64) % 64);
        void* a = nemf::align_up(static_cast<void*>(p));
        const void* ca = nemf::align_up(static_cast<const void*>(p));
        CHECK(a == ca);
        CHECK(static_cast<unsigned char*>(a) == p + pad);
        CHECK(nemf::is_aligned(a, nemf::cache_line_bytes));
        CHECK(nemf::is_aligned(p, 64) == (off % 64 == 0));
        CHECK(nemf::align_padding(p, 16) == (16 - off % 16) % 16);
    }
}

TEST_CASE("make_error builds a failed result with the message, cut to the capacity") {
    const nemf::result r = nemf::make_error(nemf::status::bad_argument, "the blend weight must be in [0, 1]");
    CHECK(!r.ok());
    CHECK(r.code == nemf::status::bad_argument);
    CHECK(std::strcmp(r.message, "the blend weight must be in [0, 1]") == 0);
    char long_text[400];
    std::memset(long_text, 'x', sizeof long_text - 1);
    long_text[sizeof long_text - 1] = '\0';
    const nemf::result l = nemf::make_error(nemf::status::truncated, long_text);
    CHECK(std::strlen(l.message) == nemf::result::message_capacity - 1);
    const nemf::result e = nemf::make_error(nemf::status::null_argument, nullptr);
    CHECK(e.code == nemf::status::null_argument);
    CHECK(e.message[0] == '\0');
}
