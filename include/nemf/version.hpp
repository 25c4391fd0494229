// nemf: library version (semantic versioning; the blob format has its own version, see blob.hpp).
#pragma once

#define NEMF_VERSION_MAJOR 0
#define NEMF_VERSION_MINOR 1
#define NEMF_VERSION_PATCH 0

namespace nemf {
constexpr int version_major = NEMF_VERSION_MAJOR;
constexpr int version_minor = NEMF_VERSION_MINOR;
constexpr int version_patch = NEMF_VERSION_PATCH;
}  // namespace nemf
