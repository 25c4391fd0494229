// nemf::detail: the definitions of nemf::model's members declared in nemf/blob.hpp. Included by that header
// after the section readers (detail/blob_sections.hpp, blob_encoder.hpp, blob_fixed_point.hpp).
#pragma once

#include <cstddef>
#include <cstdint>
#include <new>
#include <type_traits>

namespace nemf {

// The steps of weights_format.md §8 in order, each by its reader; the first failure is the result.
// The readers fill `out` in place (no second model on the stack: create's frame stays small on
// microcontrollers); `out` becomes valid only at the end (bytes_ is set last), and a failure resets it.
// Resetting constructs a default model in place (placement new: no allocation); `out = model{}` would
// build the default model on the stack first (5 KB on 32-bit ARM).
inline void model::reset(model& m) noexcept {
    static_assert(std::is_trivially_destructible<model>::value, "reset() constructs over a live model");
    ::new (static_cast<void*>(&m)) model();
}

inline result model::create(const void* data, std::size_t size, model& out, const validate_options& options) noexcept {
    result r;
    reset(out);
    detail::blob_header h;
    detail::blob_sections s;
    model& m = out;
    detail::tensor_table tt;
    detail::decoder_tensors d;
    const bool ok =
        detail::read_header(data, size, h, r) && detail::verify_checksum(h, options, r) &&
        detail::read_section_table(h, s, r) && detail::read_architecture(s.arch.data, m.arch_, r) &&
        detail::read_tensor_table(h, s.tensors, options, tt, r) &&
        detail::read_decoder_tensors(tt, h.version, m.arch_, d, r) &&
        (s.skeleton.data == nullptr || detail::read_skeleton(s.skeleton, m.arch_, m.skeleton_, r)) &&
        (s.skeleton_map.data == nullptr ||
         detail::read_skeleton_map(s.skeleton_map, m.skeleton_map_, m.skeleton_map_size_, r)) &&
        (s.prior.data == nullptr || detail::read_prior(s.prior, m.arch_, m.prior_, r)) &&
        (s.encoders[0].data == nullptr ||
         detail::read_encoder(s.encoders[0], tt, m.arch_.z_l_size, "LENC", m.encoders_[0], r)) &&
        (s.encoders[1].data == nullptr ||
         detail::read_encoder(s.encoders[1], tt, m.arch_.z_g_size, "GENC", m.encoders_[1], r)) &&
        (s.encoders[2].data == nullptr ||
         detail::read_inbetween_encoder(s.encoders[2], tt, m.arch_.z_l_size, "LENM", m.encoders_[0], m.encoders_[2], r)) &&
        (s.encoders[3].data == nullptr ||
         detail::read_inbetween_encoder(s.encoders[3], tt, m.arch_.z_g_size, "GENM", m.encoders_[1], m.encoders_[3], r)) &&
        (s.fixed.data == nullptr ||
         detail::read_fixed_point(s.fixed, m.arch_, d.local_weights, d.global_weights, m.fixed_, r));
    if (!ok) {
        reset(out);
        return r;
    }

    m.total_size_ = h.total;
    m.tensor_table_ = tt.entries;
    m.tensor_count_ = tt.count;
    m.local_wv_ = d.local_weights;
    m.local_b_ = d.local_bias;
    m.global_wv_ = d.global_weights;
    m.global_b_ = d.global_bias;
    m.weight_dtype_ = d.weight_type;
    m.mixed_dtype_ = d.mixed;
    m.version_ = h.version;
    m.checksum_ = h.checksum;
    m.checksum_verified_ = options.verify_checksum;
    m.bytes_ = h.bytes;
    return r;
}

inline tensor_info model::tensor(std::uint32_t i) const noexcept {
    NEMF_ASSERT(i < tensor_count_);
    return detail::tensor_table{bytes_, tensor_table_, tensor_count_}.tensor(i);
}

inline bool model::find_tensor(const char* name, tensor_info& out) const noexcept {
    return valid() && detail::tensor_table{bytes_, tensor_table_, tensor_count_}.find(name, out);
}

inline std::uint64_t model::parameter_count() const noexcept {
    std::uint64_t n = 0;
    for (std::uint32_t i = 0; i < tensor_count_; ++i) n += tensor(i).element_count();
    return n;
}

}  // namespace nemf
