// nemf: how the library writes a result's message (error.hpp) without printf or allocation. Not a public
// header.
#pragma once

#include <cstddef>
#include <cstdint>

#include "nemf/error.hpp"

namespace nemf {

namespace detail {

// Appends text and integers to a result's message without printf (firmware-friendly, no locale).
class message_writer {
public:
    explicit message_writer(result& r) noexcept : buf_(r.message), len_(0) { buf_[0] = '\0'; }

    message_writer& text(const char* s) noexcept {
        while (s && *s && len_ + 1 < result::message_capacity) buf_[len_++] = *s++;
        buf_[len_] = '\0';
        return *this;
    }
    // Appends at most n characters of s (for fixed-width names that may lack a terminator).
    message_writer& text_n(const char* s, std::size_t n) noexcept {
        for (std::size_t i = 0; i < n && s[i] && len_ + 1 < result::message_capacity; ++i) {
            const char c = s[i];
            buf_[len_++] = (c >= 32 && c < 127) ? c : '?';
        }
        buf_[len_] = '\0';
        return *this;
    }
    message_writer& num(std::uint64_t v) noexcept {
        char tmp[24];
        int n = 0;
        do {
            tmp[n++] = static_cast<char>('0' + v % 10);
            v /= 10;
        } while (v != 0);
        while (n > 0 && len_ + 1 < result::message_capacity) buf_[len_++] = tmp[--n];
        buf_[len_] = '\0';
        return *this;
    }
    message_writer& snum(std::int64_t v) noexcept {
        if (v < 0) {
            text("-");
            return num(static_cast<std::uint64_t>(-(v + 1)) + 1u);
        }
        return num(static_cast<std::uint64_t>(v));
    }
    message_writer& hex(std::uint32_t v) noexcept {
        static constexpr char digits[] = "0123456789abcdef";
        text("0x");
        for (int shift = 28; shift >= 0; shift -= 4) {
            if (len_ + 1 >= result::message_capacity) break;
            buf_[len_++] = digits[(v >> shift) & 0xFu];
        }
        buf_[len_] = '\0';
        return *this;
    }

private:
    char* buf_;
    std::size_t len_;
};

// Starts a failed result: fail(r, status::x).text("...").num(3);
inline message_writer fail(result& r, status code) noexcept {
    r.code = code;
    return message_writer(r);
}

}  // namespace detail

inline result make_error(status code, const char* message) noexcept {
    result r;
    detail::fail(r, code).text(message);
    return r;
}

}  // namespace nemf
