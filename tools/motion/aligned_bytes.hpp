// nemf tools: an owning byte buffer whose data starts on a cache line (nemf::align_up), for blobs used
// in place and for the library's workspaces.
#pragma once

#include <cstddef>
#include <vector>

#include "nemf/memory.hpp"

namespace nemf {
namespace motion {

struct aligned_bytes {
    std::vector<unsigned char> storage;
    unsigned char* data = nullptr;  // aligned to nemf::cache_line_bytes, `size` bytes usable
    std::size_t size = 0;
    // Makes `n` bytes usable. Zero-filled when it grows; reused as it is otherwise (the library's
    // workspaces are scratch, so repeated calls do not pay for fresh pages again).
    void resize(std::size_t n) {
        if (storage.size() < n + cache_line_bytes) storage.assign(n + cache_line_bytes, 0);
        data = static_cast<unsigned char*>(align_up(storage.data()));
        size = n;
    }
};

}  // namespace motion
}  // namespace nemf
