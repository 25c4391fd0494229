// Tests of include/nemf/blob.hpp: the committed v1, v2 and v3 fixtures, every rejection path, truncations and
// random corruptions (never a crash or an out-of-bounds read: this file also runs under ASan/UBSan).
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "nemf/nemf.hpp"
#include "test_support.hpp"

using nemf_test::aligned_buffer;
using nemf_test::get_u32;
using nemf_test::get_u64;
using nemf_test::put_u32;
using nemf_test::put_u64;
using nemf_test::section_offset;

namespace {

// A committed fixture of tests/fixtures.
aligned_buffer load_fixture(const char* name) {
    aligned_buffer b;
    REQUIRE_MESSAGE(nemf_test::read_file(nemf_test::fixture_path(name), b), name);
    return b;
}

// Recomputes the checksum after an edit, so that the structural checks behind it are reached.
void reseal(aligned_buffer& b) { put_u32(b.data() + 24, nemf::blob_checksum(b.data(), get_u64(b.data() + 16))); }

// Offset of a tensor-table entry by name.
std::uint64_t tensor_entry(const aligned_buffer& b, const char* name) {
    const std::uint64_t t = section_offset(b, nemf::blob_layout::kind_tensors);
    const std::uint32_t n = get_u32(b.data() + t);
    for (std::uint32_t i = 0; i < n; ++i) {
        const std::uint64_t e = t + 16 + 96 * std::uint64_t(i);
        if (std::strcmp(reinterpret_cast<const char*>(b.data() + e), name) == 0) return e;
    }
    FAIL("no tensor " << name);
    return 0;
}

nemf::result create(const aligned_buffer& b, bool checksum = true) {
    nemf::model m;
    nemf::validate_options o;
    o.verify_checksum = checksum;
    return nemf::model::create(b.data(), b.size(), m, o);
}

// Validates a copy of `base` changed by `change(copy)`, resealed unless `seal` is false.
template <class Change>
nemf::result edited(const aligned_buffer& base, Change&& change, bool seal = true) {
    aligned_buffer b = base;
    change(b);
    if (seal) reseal(b);
    return create(b);
}

bool contains(const nemf::result& r, const char* text) { return std::string(r.message).find(text) != std::string::npos; }

// Decodes a few frames; true when every value is finite or decode refused with an error code.
bool decodes_finite_or_refuses(const nemf::model& m, std::mt19937& rng) {
    const auto& a = m.arch();
    std::normal_distribution<float> normal;
    std::vector<float> z_l(a.z_l_size), z_g(a.z_g_size);
    for (auto& v : z_l) v = normal(rng);
    for (auto& v : z_g) v = normal(rng);
    std::vector<float> mem(nemf::binding_size_bytes(m) / 4);
    nemf::latent_binding b;
    if (!nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), mem.data(), mem.size() * 4, b)) return true;
    aligned_buffer ws(nemf::workspace_size_bytes(m));
    std::vector<float> local(a.local_out), global(a.global_out);
    std::vector<glm::vec3> pos(a.num_joints);
    std::vector<glm::quat> q(a.num_joints);
    glm::mat3 root;
    for (float t : {-1.0f, -0.3f, 0.5f, 2.5f}) {
        nemf::frame_outputs out;
        out.local_head = local.data();
        out.global_head = a.has_global_head() ? global.data() : nullptr;
        if (m.has_skeleton()) {
            out.positions = pos.data();
            out.local_quaternions = q.data();
        }
        if (a.find_segment(nemf::channel_meaning::root_orientation_6d)) out.root_orientation = &root;
        if (nemf::decode_frame(b, t, ws.data(), ws.size(), out) != nemf::status::ok) continue;  // refused: fine
        for (float v : local)
            if (!std::isfinite(v)) return false;
        for (float v : global)
            if (!std::isfinite(v)) return false;
        if (m.has_skeleton()) {
            for (const auto& p : pos)
                if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) return false;
            for (const auto& r : q)
                if (!std::isfinite(r.w) || !std::isfinite(r.x) || !std::isfinite(r.y) || !std::isfinite(r.z)) return false;
        }
    }
    return true;
}

struct corruption_counts {
    int trials = 0, checksum_rejected = 0, structure_rejected = 0, accepted = 0, bad_decodes = 0;
};

// `trials` random corruptions of `good`, each different from it: one bit, one byte, or a burst of 1..16
// bytes, half of the bursts in the first `head` bytes. Each is validated with the checksum and without it;
// the blobs accepted without it are decoded.
corruption_counts corrupt_randomly(const aligned_buffer& good, unsigned seed, std::size_t head, int trials) {
    std::mt19937 rng(seed);
    std::uniform_int_distribution<std::size_t> pos(0, good.size() - 1);
    std::uniform_int_distribution<int> byte(0, 255), len(1, 16), kind(0, 3);
    corruption_counts c;
    c.trials = trials;
    for (int i = 0; i < trials; ++i) {
        aligned_buffer b = good;
        const int k = kind(rng);
        std::size_t at = pos(rng);
        if (k == 0) {
            b.data()[at] = static_cast<unsigned char>(b.data()[at] ^ (1u << (byte(rng) % 8)));  // one bit
        } else {
            if (k == 3) at %= head;
            const int n = k == 1 ? 1 : len(rng);
            for (int j = 0; j < n && at + std::size_t(j) < b.size(); ++j) b.data()[at + j] = static_cast<unsigned char>(byte(rng));
        }
        if (std::memcmp(b.data(), good.data(), good.size()) == 0) {
            --i;
            continue;
        }
        if (!create(b, true).ok()) ++c.checksum_rejected;
        // Without the checksum the structural checks must hold on their own.
        nemf::model m;
        nemf::validate_options o;
        o.verify_checksum = false;
        if (!nemf::model::create(b.data(), b.size(), m, o).ok()) {
            ++c.structure_rejected;
            continue;
        }
        ++c.accepted;
        if (!decodes_finite_or_refuses(m, rng)) ++c.bad_decodes;
    }
    return c;
}

}  // namespace

TEST_CASE("CRC-32 is zlib's") {
    const char* check = "123456789";
    CHECK(nemf::crc32_update(0, check, 9) == 0xCBF43926u);
    CHECK(nemf::crc32_update(nemf::crc32_update(0, check, 4), check + 4, 5) == 0xCBF43926u);
}

TEST_CASE("the committed v1 fixture validates and describes the small generative model") {
    aligned_buffer b = load_fixture("small_v1.nemf");
    nemf::model m;
    const nemf::result r = nemf::model::create(b.data(), b.size(), m);
    REQUIRE_MESSAGE(r.ok(), r.message);
    CHECK(m.format() == 1);
    CHECK(m.checksum_verified());
    const auto& a = m.arch();
    CHECK(a.kind == nemf::model_kind::generative);
    CHECK(a.hidden == 32);
    CHECK(a.num_layers == 11);
    CHECK(a.pe_bandwidth == 7);
    CHECK(a.z_l_size == 16);
    CHECK(a.z_g_size == 8);
    CHECK(a.local_head_layer == 7);
    CHECK(a.global_head_layer == 10);
    CHECK(a.local_out == 144);
    CHECK(a.global_out == 6);
    CHECK(a.num_joints == 24);
    CHECK(a.root_transform);
    CHECK(a.layers[0].in_features == 14 + 16);
    CHECK(a.layers[3].in_features == 32 + 14 + 16);
    CHECK(a.layers[9].in_features == 32 + 14 + 16 + 8);
    CHECK(a.layers[9].col_z_g == 32 + 14 + 16);
    CHECK(a.num_joint_copies == 2);
    CHECK(a.joint_copies[0].dst == 22);
    CHECK(a.joint_copies[0].src == 20);
    REQUIRE(m.has_skeleton());
    CHECK(std::string(m.skeleton().joint_name(15)) == "Head");
    CHECK(m.skeleton().parents[15] == 12);
    // Tensors are used in place: pointers into the caller's bytes, 64-aligned.
    const auto* w = reinterpret_cast<const unsigned char*>(m.layer(0).weight);
    CHECK(w >= b.data());
    CHECK(w < b.data() + b.size());
    CHECK(reinterpret_cast<std::uintptr_t>(w) % 64 == 0);
    nemf::tensor_info t;
    CHECK(m.find_tensor("mlp.4.fc.weight", t));
    CHECK(t.shape[0] == 32);
    CHECK_FALSE(m.find_tensor("mlp.11.fc.weight", t));
}

TEST_CASE("each kind of bad blob gets its own code and a message") {
    const aligned_buffer good = load_fixture("small_v1.nemf");
    auto edit = [&](auto&& change, bool seal = true) { return edited(good, change, seal); };
    nemf::result r;

    nemf::model m;
    r = nemf::model::create(nullptr, 100, m);
    CHECK(r.code == nemf::status::null_argument);
    r = nemf::model::create(good.data() + 4, good.size() - 4, m);
    CHECK(r.code == nemf::status::misaligned_buffer);

    r = edit([](aligned_buffer& b) { b.data()[0] = 'X'; });
    CHECK(r.code == nemf::status::bad_magic);
    r = edit([](aligned_buffer& b) { put_u32(b.data() + 4, 0x04030201u); });
    CHECK(r.code == nemf::status::unsupported_endianness);
    CHECK(contains(r, "big-endian"));
    r = edit([](aligned_buffer& b) { put_u32(b.data() + 8, 4); });  // 2 and 3 exist (weights_format.md §9)
    CHECK(r.code == nemf::status::unsupported_version);
    CHECK(contains(r, "format_version 4"));
    r = edit([](aligned_buffer& b) { b.data()[50] = 1; });
    CHECK(r.code == nemf::status::bad_header);
    r = edit([](aligned_buffer& b) { b.data()[b.size() - 1] ^= 0x40; }, false);
    CHECK(r.code == nemf::status::checksum_mismatch);
    CHECK(contains(r, "checksum"));
    r = edit([](aligned_buffer& b) { put_u32(b.data() + 28, 0); });
    CHECK(r.code == nemf::status::bad_section_table);

    const std::uint64_t arch = section_offset(good, nemf::blob_layout::kind_arch);
    r = edit([&](aligned_buffer& b) { put_u32(b.data() + arch + 8, 40); });
    CHECK(r.code == nemf::status::bad_architecture);
    CHECK(contains(r, "num_layers"));
    r = edit([&](aligned_buffer& b) { b.data()[arch + 72] = 1; });  // layer 0 takes h
    CHECK(r.code == nemf::status::bad_architecture);
    r = edit([&](aligned_buffer& b) { put_u32(b.data() + arch + 16, 17); });  // z_l 16 -> 17
    CHECK(r.code == nemf::status::shape_mismatch);
    CHECK(contains(r, "mlp.0.fc.weight"));

    const std::uint64_t e = tensor_entry(good, "mlp.3.fc.bias");
    r = edit([&](aligned_buffer& b) { b.data()[e + 4] = 'X'; });  // rename: "mlp.X..."
    CHECK(r.code == nemf::status::missing_tensor);
    CHECK(contains(r, "mlp.3.fc.bias"));
    r = edit([&](aligned_buffer& b) { put_u32(b.data() + e + 48, 2); });
    CHECK(r.code == nemf::status::unsupported_dtype);
    r = edit([&](aligned_buffer& b) { put_u64(b.data() + e + 72, get_u64(b.data() + e + 72) + 4); });
    CHECK(r.code == nemf::status::bad_tensor);
    r = edit([&](aligned_buffer& b) { put_u64(b.data() + e + 72, b.size()); });
    CHECK(r.code == nemf::status::bad_tensor);
    const std::uint64_t other = tensor_entry(good, "mlp.4.fc.bias");
    r = edit([&](aligned_buffer& b) { std::memcpy(b.data() + e + 72, b.data() + other + 72, 8); });
    CHECK(r.code == nemf::status::bad_tensor);
    CHECK(contains(r, "overlaps"));
    r = edit([&](aligned_buffer& b) {
        const float nan = std::nanf("");
        std::memcpy(b.data() + get_u64(b.data() + e + 72) + 8, &nan, 4);
    });
    CHECK(r.code == nemf::status::non_finite_weights);
    CHECK(contains(r, "mlp.3.fc.bias"));

    const std::uint64_t skel = section_offset(good, nemf::blob_layout::kind_skeleton);
    r = edit([&](aligned_buffer& b) { put_u32(b.data() + skel + 16 + 4 * 5, 9); });  // parent after child
    CHECK(r.code == nemf::status::bad_skeleton);
}

TEST_CASE("a failed create leaves its output a default model, also over a valid one it had begun to refill") {
    const aligned_buffer good = load_fixture("small_v1.nemf");
    nemf::model m;
    REQUIRE(nemf::model::create(good.data(), good.size(), m).ok());
    REQUIRE(m.arch().num_layers > 0);
    // z_l 16 -> 17: refused by the tensor shapes, after create has read the architecture into `m`.
    aligned_buffer b = good;
    put_u32(b.data() + section_offset(good, nemf::blob_layout::kind_arch) + 16, 17);
    nemf::validate_options o;
    o.verify_checksum = false;
    CHECK(nemf::model::create(b.data(), b.size(), m, o).code == nemf::status::shape_mismatch);
    CHECK_FALSE(m.valid());
    const nemf::model fresh;
    CHECK(m.arch().num_layers == fresh.arch().num_layers);
    CHECK(m.arch().z_l_size == fresh.arch().z_l_size);
    CHECK(m.arch().global_head_layer == fresh.arch().global_head_layer);
    CHECK(m.arch().layers[0].in_features == fresh.arch().layers[0].in_features);
    CHECK(m.tensor_count() == 0);
    CHECK(m.format() == 0);
    CHECK_FALSE(m.has_skeleton());
    // And a valid blob afterwards makes it valid again.
    REQUIRE(nemf::model::create(good.data(), good.size(), m).ok());
    CHECK(m.arch().z_l_size == 16);
}

TEST_CASE("every truncation is rejected") {
    const aligned_buffer good = load_fixture("small_v1.nemf");
    std::size_t rejected = 0, restructured = 0;
    for (std::size_t n = 0; n < good.size(); ++n) {
        nemf::model m;
        if (!nemf::model::create(good.data(), n, m).ok()) ++rejected;
    }
    // A truncation whose header was rewritten to the shorter size (and resealed) must fail on
    // structure: some section or tensor now lies outside the blob.
    for (std::size_t n = 64; n < good.size(); n += 64) {
        aligned_buffer b(n);
        std::memcpy(b.data(), good.data(), n);
        put_u64(b.data() + 16, n);
        reseal(b);
        if (!create(b).ok()) ++restructured;
    }
    MESSAGE("truncations rejected: " << rejected << " of " << good.size() << ", resealed: " << restructured << " of "
                                     << good.size() / 64 - 1);
    CHECK(rejected == good.size());
    CHECK(restructured == good.size() / 64 - 1);
}

TEST_CASE("10,000 random corruptions of the v1 and v2 fixtures: rejected, or decoded to finite numbers") {
    // The tables (and, in v2, the first tensors and their scales) lie in the first `head` bytes.
    const struct {
        const char* name;
        unsigned seed;
        std::size_t head;
    } fixtures[] = {{"small_v1.nemf", 12345u, 4096}, {"small_v2_int8.nemf", 54321u, 8192}};
    for (const auto& f : fixtures) {
        const std::string name = f.name;
        CAPTURE(name);
        const corruption_counts c = corrupt_randomly(load_fixture(f.name), f.seed, f.head, 10000);
        MESSAGE(name << ": " << c.trials << " corruptions; rejected with checksum " << c.checksum_rejected
                       << "; without checksum: rejected " << c.structure_rejected << ", accepted " << c.accepted
                       << " (decoding non-finite: " << c.bad_decodes << ")");
        CHECK(c.checksum_rejected == c.trials);
        CHECK(c.bad_decodes == 0);
    }
}

// ---- Format version 2: weights in f16 / bf16 / int8 / int16 (weights_format.md §5.2) -------------------

TEST_CASE("the committed v2 fixture (int8 weights) validates; its scales and dtypes are described") {
    aligned_buffer b = load_fixture("small_v2_int8.nemf");
    nemf::model m;
    const nemf::result r = nemf::model::create(b.data(), b.size(), m);
    REQUIRE_MESSAGE(r.ok(), r.message);
    CHECK(m.format() == 2);
    CHECK(m.weight_precision() == nemf::dtype::i8);
    CHECK_FALSE(m.mixed_weight_precision());
    nemf::tensor_info t;
    REQUIRE(m.find_tensor("mlp.0.fc.weight", t));
    CHECK(t.type == nemf::dtype::i8);
    CHECK(t.data_size == std::uint64_t{32} * 30);
    REQUIRE(t.scales != nullptr);
    CHECK(reinterpret_cast<std::uintptr_t>(t.scales) % 64 == 0);
    REQUIRE(m.find_tensor("mlp.0.fc.bias", t));
    CHECK(t.type == nemf::dtype::f32);
    CHECK(t.scales == nullptr);
    CHECK(m.layer(0).weight == nullptr);
    CHECK(m.layer(0).weights.type == nemf::dtype::i8);
    CHECK(m.layer(0).bias != nullptr);
    CHECK(m.local_head_weights().rows == m.arch().local_out);
    CHECK(m.global_head_weights().scales != nullptr);
    CHECK(m.parameter_count() == 27574);
    // The v1 fixture: f32 weights, the float pointers are the views' data.
    aligned_buffer b1 = load_fixture("small_v1.nemf");
    nemf::model m1;
    REQUIRE(nemf::model::create(b1.data(), b1.size(), m1).ok());
    CHECK(m1.weight_precision() == nemf::dtype::f32);
    CHECK(m1.layer(4).weight == m1.layer(4).weights.f32());
    CHECK(m1.local_head_weight() == m1.local_head_weights().data);
}

TEST_CASE("v2 blobs: bad scales, dtypes and sizes get their own code and message") {
    const aligned_buffer good = load_fixture("small_v2_int8.nemf");
    auto edit = [&](auto&& change) { return edited(good, change); };
    const std::uint64_t w = tensor_entry(good, "mlp.2.fc.weight");
    const std::uint64_t scales = get_u64(good.data() + w + 88);
    REQUIRE(scales != 0);
    nemf::result r;
    for (float bad : {0.0f, -1.0f, std::nanf(""), std::numeric_limits<float>::infinity()}) {
        r = edit([&](aligned_buffer& b) { std::memcpy(b.data() + scales + 4 * 7, &bad, 4); });
        CHECK(r.code == nemf::status::bad_tensor);
        CHECK(contains(r, "row scale 7"));
        CHECK(contains(r, "mlp.2.fc.weight"));
    }
    r = edit([&](aligned_buffer& b) { put_u64(b.data() + w + 88, 0); });  // int8 without scales
    CHECK(r.code == nemf::status::bad_tensor);
    CHECK(contains(r, "row scales"));
    r = edit([&](aligned_buffer& b) { put_u64(b.data() + w + 88, scales + 4); });  // misaligned
    CHECK(r.code == nemf::status::bad_tensor);
    r = edit([&](aligned_buffer& b) { put_u64(b.data() + w + 88, b.size() - 64); });  // runs past the end
    CHECK(r.code == nemf::status::bad_tensor);
    r = edit([&](aligned_buffer& b) { put_u64(b.data() + w + 88, get_u64(b.data() + w + 72)); });  // onto its data
    CHECK(r.code == nemf::status::bad_tensor);
    CHECK(contains(r, "overlap"));
    const std::uint64_t other = tensor_entry(good, "mlp.5.fc.weight");
    r = edit([&](aligned_buffer& b) { std::memcpy(b.data() + w + 88, b.data() + other + 88, 8); });  // shared scales
    CHECK(r.code == nemf::status::bad_tensor);
    CHECK(contains(r, "overlaps another tensor"));
    r = edit([&](aligned_buffer& b) { put_u32(b.data() + w + 48, 5); });  // int16: data_size now wrong
    CHECK(r.code == nemf::status::bad_tensor);
    CHECK(contains(r, "data_size"));
    r = edit([&](aligned_buffer& b) { put_u32(b.data() + w + 48, 2); });  // f16 with a scale offset
    CHECK(r.code == nemf::status::bad_tensor_table);
    CHECK(contains(r, "scale_offset must be 0 for f16"));
    r = edit([&](aligned_buffer& b) { put_u32(b.data() + 8, 1); });  // the same bytes claimed as version 1
    CHECK(r.code == nemf::status::unsupported_dtype);
    CHECK(contains(r, "needs format version 2"));
    // Biases stay f32: an f16 bias (a valid tensor on its own) is refused by name.
    const std::uint64_t bias = tensor_entry(good, "mlp.2.fc.bias");
    r = edit([&](aligned_buffer& b) {
        put_u32(b.data() + bias + 48, 2);
        put_u64(b.data() + bias + 80, 64);
    });
    CHECK(r.code == nemf::status::unsupported_dtype);
    CHECK(contains(r, "mlp.2.fc.bias"));
    CHECK(contains(r, "must be f32"));
    // An f16 weight holding NaN: mlp.2.fc.weight's int8 bytes re-typed as f16 of half the columns.
    r = edit([&](aligned_buffer& b) {
        // mlp.2.fc.weight is (32, 62) int8 = 1984 bytes; as f16 (32, 31) it needs 1984 bytes too.
        put_u32(b.data() + w + 48, 2);
        put_u32(b.data() + w + 60, 31);
        put_u64(b.data() + w + 88, 0);
        const std::uint16_t nan16 = 0x7E00;
        std::memcpy(b.data() + get_u64(b.data() + w + 72), &nan16, 2);
    });
    CHECK(r.code == nemf::status::non_finite_weights);
}

// ---- Format version 3: latent columns stored apart (weights_format.md §4.1, layer flag bit 2) ---------

namespace {
constexpr std::uint64_t layer_record(std::uint32_t i) { return 72 + 8 * std::uint64_t(i); }
}  // namespace

TEST_CASE("the committed v3 fixtures hold the v1 / v2 matrices with the latent columns apart, element for element") {
    const char* pairs[2][2] = {{"small_v3.nemf", "small_v1.nemf"}, {"small_v3_int8.nemf", "small_v2_int8.nemf"}};
    for (const auto& pair : pairs) {
        CAPTURE(pair[0]);
        aligned_buffer b3 = load_fixture(pair[0]), b1 = load_fixture(pair[1]);
        nemf::model m3, m1;
        const nemf::result r = nemf::model::create(b3.data(), b3.size(), m3);
        REQUIRE_MESSAGE(r.ok(), r.message);
        REQUIRE(nemf::model::create(b1.data(), b1.size(), m1).ok());
        CHECK(m3.format() == 3);
        CHECK(m3.parameter_count() == m1.parameter_count());
        const nemf::architecture& a = m3.arch();
        std::size_t compared = 0, differ = 0;
        for (std::uint32_t i = 0; i < a.num_layers; ++i) {
            CAPTURE(i);
            const nemf::layer_info& l3 = m3.layer(i);
            const nemf::layer_info& l1 = m1.layer(i);
            CHECK(l3.latent_apart);
            CHECK_FALSE(l1.latent_apart);
            CHECK(l1.latent_col == l1.in_features);
            CHECK(l1.weights.cols == l1.in_features);
            CHECK_FALSE(l1.latent_weights.valid());
            const std::uint32_t k = i == 0 ? 14u : 32u + 14u;  // [PE] or [h, PE] before the latents
            CHECK(l3.latent_col == k);
            CHECK(l3.weights.cols == k);
            CHECK(l3.weights.stride == k);
            CHECK(l3.latent_weights.cols == l3.in_features - k);
            CHECK(l3.latent_weights.stride == l3.in_features - k);
            CHECK(static_cast<const unsigned char*>(l3.latent_weights.data) ==
                  static_cast<const unsigned char*>(l3.weights.data) + std::size_t{a.hidden} * k * nemf::dtype_size(l3.weights.type));
            CHECK(l3.latent_weights.scales == l3.weights.scales);
            for (std::uint32_t c = 0; c < l3.in_features; ++c)
                for (std::uint32_t o = 0; o < a.hidden; ++o, ++compared)
                    if (l3.columns(c, 1).at(o, 0) != l1.columns(c, 1).at(o, 0)) ++differ;
        }
        CHECK(compared == 32u * (30 + 7 * 62 + 3 * 70));  // every element of the 11 block matrices
        CHECK(differ == 0);
    }
}

TEST_CASE("v3: flag bit 2 is refused before version 3, without a latent, or with h / PE after a latent") {
    const aligned_buffer v1 = load_fixture("small_v1.nemf"), v3 = load_fixture("small_v3.nemf");
    const std::uint64_t arch1 = section_offset(v1, nemf::blob_layout::kind_arch);
    const std::uint64_t arch3 = section_offset(v3, nemf::blob_layout::kind_arch);
    // `base` changed by `change` (given the copy's bytes and its ARCH record), resealed, validated.
    auto edit = [](const aligned_buffer& base, std::uint64_t arch, auto&& change) {
        return edited(base, [&](aligned_buffer& b) { change(b.data(), b.data() + arch); });
    };
    // a v1 blob cannot set it
    nemf::result r = edit(v1, arch1, [](unsigned char*, unsigned char* a) { a[layer_record(3) + 4] |= 4u; });
    CHECK(r.code == nemf::status::bad_architecture);
    CHECK_MESSAGE(contains(r, "needs format version 3"), r.message);
    // nor a v3 blob relabelled as v2
    r = edit(v3, arch3, [](unsigned char* p, unsigned char*) { put_u32(p + 8, 2); });
    CHECK(r.code == nemf::status::bad_architecture);
    CHECK_MESSAGE(contains(r, "version 2"), r.message);
    // PE after the latent: [z_l, PE]
    auto swap_inputs = [](unsigned char*, unsigned char* a) {
        a[layer_record(0)] = 3;
        a[layer_record(0) + 1] = 2;
    };
    r = edit(v3, arch3, swap_inputs);
    CHECK(r.code == nemf::status::bad_architecture);
    CHECK_MESSAGE(contains(r, "after a latent"), r.message);
    // the same order without the flag is a valid architecture (the tensor shapes still match)
    r = edit(v1, arch1, swap_inputs);
    CHECK_MESSAGE(r.ok(), r.message);
    // the flag on a block without a latent: [PE]
    r = edit(v3, arch3, [](unsigned char*, unsigned char* a) { a[layer_record(0) + 1] = 0; });
    CHECK(r.code == nemf::status::bad_architecture);
    CHECK_MESSAGE(contains(r, "takes no latent"), r.message);
    // unknown flag bits stay refused
    r = edit(v3, arch3, [](unsigned char*, unsigned char* a) { a[layer_record(5) + 4] |= 8u; });
    CHECK(r.code == nemf::status::bad_architecture);
    // a version after 3 is not read
    r = edit(v3, arch3, [](unsigned char* p, unsigned char*) { put_u32(p + 8, 4); });
    CHECK(r.code == nemf::status::unsupported_version);
    CHECK_MESSAGE(contains(r, "1..3"), r.message);
}

// weights_format.md §11: the SMAP section (the skeleton map's JSON text), checked as text, never parsed.
TEST_CASE("SMAP: the skeleton map text is exposed as stored; bad text gets bad_skeleton with the byte") {
    const aligned_buffer good = load_fixture("small_v1_smap.nemf");
    const aligned_buffer plain = load_fixture("small_v1.nemf");
    nemf::model m, p;
    REQUIRE(nemf::model::create(good.data(), good.size(), m));
    REQUIRE(nemf::model::create(plain.data(), plain.size(), p));
    CHECK(!p.has_skeleton_map());
    CHECK(p.skeleton_map() == nullptr);
    CHECK(p.skeleton_map_size() == 0);
    REQUIRE(m.has_skeleton_map());
    // The section table entry of SMAP: the exposed bytes are exactly the section's.
    const std::uint32_t kind = nemf::blob_layout::kind_skeleton_map;
    std::uint64_t off = 0, size = 0, entry = 0;
    for (std::uint32_t i = 0; i < get_u32(good.data() + 28); ++i) {
        const std::uint64_t e = get_u64(good.data() + 32) + 32 * std::uint64_t(i);
        if (get_u32(good.data() + e) == kind) off = get_u64(good.data() + e + 8), size = get_u64(good.data() + e + 16), entry = e;
    }
    REQUIRE(off != 0);
    CHECK(reinterpret_cast<const unsigned char*>(m.skeleton_map()) == good.data() + off);
    CHECK(m.skeleton_map_size() == size);
    const std::string text(m.skeleton_map(), m.skeleton_map_size());
    CHECK(text.front() == '{');
    CHECK(text.find("\"bandai-namco\"") != std::string::npos);
    // The rest of the blob is small_v1's model: the same decode, bit for bit.
    std::vector<float> zl(16, 0.25f), zg(8, -0.5f), mem1(nemf::binding_size_bytes(m) / 4), mem2(mem1.size());
    nemf::latent_binding b1, b2;
    REQUIRE(nemf::bind(m, zl.data(), zl.size(), zg.data(), zg.size(), mem1.data(), mem1.size() * 4, b1));
    REQUIRE(nemf::bind(p, zl.data(), zl.size(), zg.data(), zg.size(), mem2.data(), mem2.size() * 4, b2));
    std::vector<unsigned char> ws(nemf::workspace_size_bytes(m));
    std::vector<float> h1(m.arch().local_out), h2(h1.size());
    nemf::frame_outputs o1, o2;
    o1.local_head = h1.data();
    o2.local_head = h2.data();
    REQUIRE(nemf::decode_frame(b1, 0.3f, ws.data(), ws.size(), o1) == nemf::status::ok);
    REQUIRE(nemf::decode_frame(b2, 0.3f, ws.data(), ws.size(), o2) == nemf::status::ok);
    CHECK(std::memcmp(h1.data(), h2.data(), h1.size() * 4) == 0);

    auto edit = [&](auto&& change) { return edited(good, change); };
    const std::size_t at = static_cast<std::size_t>(off) + text.find("bandai-namco");  // inside a JSON string
    nemf::result r = edit([&](aligned_buffer& b) { b.data()[at] = 0; });
    CHECK(r.code == nemf::status::bad_skeleton);
    CHECK(contains(r, "SMAP: control character at byte"));
    r = edit([&](aligned_buffer& b) { b.data()[at] = 0x7f; });
    CHECK(contains(r, "SMAP: control character"));
    r = edit([&](aligned_buffer& b) { b.data()[at] = 0xff; });
    CHECK(r.code == nemf::status::bad_skeleton);
    CHECK(contains(r, "SMAP: invalid UTF-8 at byte"));
    r = edit([&](aligned_buffer& b) { b.data()[at] = 0xc0, b.data()[at + 1] = 0x80; });  // overlong NUL
    CHECK(contains(r, "invalid UTF-8"));
    r = edit([&](aligned_buffer& b) { b.data()[at] = 0xed, b.data()[at + 1] = 0xa0, b.data()[at + 2] = 0x80; });  // surrogate
    CHECK(contains(r, "invalid UTF-8"));
    r = edit([&](aligned_buffer& b) { b.data()[at] = 0xe2, b.data()[at + 1] = 0x82; });  // truncated 3-byte sequence
    CHECK(contains(r, "invalid UTF-8"));
    r = edit([&](aligned_buffer& b) { b.data()[off] = '['; });
    CHECK(contains(r, "SMAP: does not start with '{'"));
    r = edit([&](aligned_buffer& b) { put_u64(b.data() + entry + 16, 1); });
    CHECK(contains(r, "SMAP: size 1 is not in 2..65536"));
    // Accepted: blanks before '{', a tab, and two-, three- and four-byte UTF-8 (é, €, 𝄞) inside a string.
    r = edit([&](aligned_buffer& b) {
        b.data()[off] = ' ';
        b.data()[off + 1] = '{';
        b.data()[at] = '\t';
        b.data()[at + 1] = 0xc3, b.data()[at + 2] = 0xa9;
        b.data()[at + 3] = 0xe2, b.data()[at + 4] = 0x82, b.data()[at + 5] = 0xac;
        b.data()[at + 6] = 0xf0, b.data()[at + 7] = 0x9d, b.data()[at + 8] = 0x84, b.data()[at + 9] = 0x9e;
    });
    CHECK(r);
}

TEST_CASE("PRIO: the latent prior is exposed as stored; each malformed field gets bad_prior with a message") {
    const aligned_buffer good = load_fixture("small_v1_prio.nemf");
    const aligned_buffer plain = load_fixture("small_v1.nemf");
    nemf::model m, p;
    REQUIRE(nemf::model::create(good.data(), good.size(), m));
    REQUIRE(nemf::model::create(plain.data(), plain.size(), p));
    CHECK(!p.has_prior());
    CHECK(p.prior().mean == nullptr);
    REQUIRE(m.has_prior());
    const nemf::architecture& a = m.arch();
    const std::uint32_t dim = a.z_l_size + a.z_g_size;
    const std::uint32_t kind = nemf::blob_layout::kind_prior;
    std::uint64_t off = 0, size = 0, entry = 0;
    for (std::uint32_t i = 0; i < get_u32(good.data() + 28); ++i) {
        const std::uint64_t e = get_u64(good.data() + 32) + 32 * std::uint64_t(i);
        if (get_u32(good.data() + e) == kind) off = get_u64(good.data() + e + 8), size = get_u64(good.data() + e + 16), entry = e;
    }
    REQUIRE(off != 0);
    const nemf::prior_view& pv = m.prior();
    CHECK(pv.dim == dim);
    CHECK(pv.rank == get_u32(good.data() + off + 8));
    CHECK(pv.rank == 2);  // the fixture's (tests/fixtures/README.md)
    CHECK(size == 32 + 4ull * dim * (2 + pv.rank));
    CHECK(reinterpret_cast<const unsigned char*>(pv.mean) == good.data() + off + 32);
    CHECK(pv.scale == pv.mean + dim);
    CHECK(pv.factor == pv.scale + dim);
    CHECK(pv.mean[0] == doctest::Approx(-0.5));  // mean[i] = i / dim - 0.5, scale 0.25
    CHECK(pv.scale[dim - 1] == doctest::Approx(0.25));

    auto edit = [&](auto&& change) { return edited(good, change); };
    struct bad_case {
        const char* what;
        std::uint64_t at;  // from the section's start
        std::uint32_t value;
        const char* message;
    };
    const float nan = std::numeric_limits<float>::quiet_NaN(), neg = -1.0f;
    std::uint32_t nan_bits, neg_bits;
    std::memcpy(&nan_bits, &nan, 4);
    std::memcpy(&neg_bits, &neg, 4);
    const bad_case cases[] = {
        {"z_l size", 0, a.z_l_size + 1, "PRIO: latent sizes"},
        {"z_g size", 4, a.z_g_size + 1, "PRIO: latent sizes"},
        {"rank past dim", 8, dim + 1, "PRIO: rank"},
        {"rank not matching the size", 8, 1, "PRIO: size"},
        {"flags", 12, 1, "PRIO: flags or reserved bytes are not zero"},
        {"reserved", 28, 1, "PRIO: flags or reserved bytes are not zero"},
        {"NaN mean", 32, nan_bits, "PRIO: value 0 is not finite"},
        {"NaN factor", 32 + 4ull * (2 * dim + 3), nan_bits, "is not finite"},
        {"negative scale", 32 + 4ull * (dim + 1), neg_bits, "PRIO: scale 1 is negative"},
    };
    for (const bad_case& c : cases) {
        CAPTURE(c.what);
        const nemf::result r = edit([&](aligned_buffer& b) { put_u32(b.data() + off + c.at, c.value); });
        CHECK(r.code == nemf::status::bad_prior);
        CHECK(contains(r, c.message));
    }
    nemf::result r = edit([&](aligned_buffer& b) { put_u64(b.data() + entry + 16, 16); });
    CHECK(r.code == nemf::status::bad_prior);
    CHECK(contains(r, "smaller than its 32-byte header"));
    r = edit([&](aligned_buffer& b) { put_u64(b.data() + entry + 16, size - 4); });
    CHECK(r.code == nemf::status::bad_prior);
    CHECK(contains(r, "is not 32 + 4 dim (2 + rank)"));
    r = edit([&](aligned_buffer& b) { put_u32(b.data() + entry + 4, 2); });  // layout version
    CHECK(r.code == nemf::status::bad_section_table);
    // Accepted: rank 0 (a diagonal prior) with the size cut to match, and a zero scale.
    r = edit([&](aligned_buffer& b) {
        put_u32(b.data() + off + 8, 0);
        put_u64(b.data() + entry + 16, 32 + 8ull * dim);
        put_u32(b.data() + off + 32 + 4ull * dim, 0);
    });
    CHECK(r);
    CHECK(std::string(nemf::status_name(nemf::status::bad_prior)) == "bad_prior");
}

TEST_CASE("LENM / GENM: the in-betweening encoders are read like LENC / GENC with the mask channel; bad ones get bad_encoder") {
    // tests/fixtures/small_v1_inbetween.nemf: small_v1.nemf with tiny LENC (6 channels), GENC (3), LENM (7),
    // GENM (4) over 16 frames, and under the unknown FourCC XENM (skipped by the library) a valid 8-channel
    // program to z_l, swapped in below as a LENM that does not fit LENC (tests/fixtures/README.md).
    const aligned_buffer good = load_fixture("small_v1_inbetween.nemf");
    nemf::model m;
    REQUIRE(nemf::model::create(good.data(), good.size(), m));
    REQUIRE(m.has_inbetween_encoders());
    using nemf::encoder_id;
    const nemf::encoder_program &lenc = m.encoder(encoder_id::local), &genc = m.encoder(encoder_id::global);
    const nemf::encoder_program &lenm = m.encoder(encoder_id::inbetween_local), &genm = m.encoder(encoder_id::inbetween_global);
    REQUIRE((lenc.present && genc.present && lenm.present && genm.present));
    CHECK(lenm.input_channels == lenc.input_channels + 1);
    CHECK(genm.input_channels == genc.input_channels + 1);
    CHECK(lenm.input_channels == 7);
    CHECK(lenm.input_frames == lenc.input_frames);
    CHECK(lenm.output_size == m.arch().z_l_size);
    CHECK(genm.output_size == m.arch().z_g_size);
    CHECK(!m.encoder(static_cast<encoder_id>(7)).present);
    // A blob without the sections has none.
    const aligned_buffer plain = load_fixture("small_v1.nemf");
    nemf::model p;
    REQUIRE(nemf::model::create(plain.data(), plain.size(), p));
    CHECK(!p.has_inbetween_encoders());
    CHECK(!p.encoder(encoder_id::inbetween_local).present);
    // The same encoders through the same encode() call: a finite latent.
    std::vector<float> x(std::size_t{lenm.input_channels} * lenm.input_frames, 0.25f), z(lenm.output_size);
    std::vector<unsigned char> ws(nemf::encoder_workspace_size_bytes(m, encoder_id::inbetween_local));
    REQUIRE(!ws.empty());
    REQUIRE(nemf::encode(m, encoder_id::inbetween_local, x.data(), x.size(), ws.data(), ws.size(), z.data()) ==
            nemf::status::ok);
    for (float v : z) CHECK(std::isfinite(v));

    // Section table entries by kind.
    auto entry_of = [&](const aligned_buffer& b, std::uint32_t kind) -> std::uint64_t {
        for (std::uint32_t i = 0; i < get_u32(b.data() + 28); ++i) {
            const std::uint64_t e = get_u64(b.data() + 32) + 32 * std::uint64_t(i);
            if (get_u32(b.data() + e) == kind) return e;
        }
        return 0;
    };
    const std::uint32_t k_lenm = nemf::blob_layout::kind_inbetween_local_encoder;
    const std::uint32_t k_xenm = nemf::blob_layout::fourcc('X', 'E', 'N', 'M');
    const std::uint32_t k_lenc = nemf::blob_layout::kind_local_encoder;
    REQUIRE(entry_of(good, k_lenm) != 0);
    REQUIRE(entry_of(good, k_xenm) != 0);
    const std::uint64_t lenm_off = section_offset(good, k_lenm);

    // A valid program whose input is not LENC's + 1 channels.
    nemf::result r = edited(good, [&](aligned_buffer& b) {
        put_u32(b.data() + entry_of(good, k_lenm), nemf::blob_layout::fourcc('Y', 'E', 'N', 'M'));
        put_u32(b.data() + entry_of(good, k_xenm), k_lenm);
    });
    CHECK(r.code == nemf::status::bad_encoder);
    CHECK(contains(r, "LENM: input 8 channels x 16 frames is not its plain encoder's 6 + 1 x 16"));
    // Without its plain encoder.
    r = edited(good, [&](aligned_buffer& b) { put_u32(b.data() + entry_of(good, k_lenc), nemf::blob_layout::fourcc('Z', 'E', 'N', 'C')); });
    CHECK(r.code == nemf::status::bad_encoder);
    CHECK(contains(r, "LENM: needs its plain encoder (LENC)"));
    // The LENC / GENC validation applies: corrupted header fields and ops.
    struct bad_case {
        const char* what;
        std::uint64_t at;
        std::uint32_t value;
        const char* message;
    };
    const bad_case cases[] = {
        {"input channels", 0, 0, "LENM: input channels/frames out of range"},
        {"num_buffers", 8, 99, "LENM: num_buffers out of range"},
        {"num_ops", 12, 0, "LENM: num_ops out of range"},
        {"output size", 16, m.arch().z_l_size + 1, "LENM: output_size"},
        {"reserved", 28, 1, "LENM: reserved field is not zero"},
        {"op 0 opcode", 32, 77, "LENM: op 0"},
        {"op 0 weight index", 32 + 12, 100000, "LENM: op 0"},
    };
    for (const bad_case& c : cases) {
        CAPTURE(c.what);
        r = edited(good, [&](aligned_buffer& b) { put_u32(b.data() + lenm_off + c.at, c.value); });
        CHECK(r.code == nemf::status::bad_encoder);
        CHECK(contains(r, c.message));
        // a failed create leaves no in-betweening encoder behind
        aligned_buffer b = good;
        put_u32(b.data() + lenm_off + c.at, c.value);
        reseal(b);
        nemf::model q;
        REQUIRE(nemf::model::create(good.data(), good.size(), q));
        CHECK(!nemf::model::create(b.data(), b.size(), q));
        CHECK(!q.has_inbetween_encoders());
    }
    // Random corruption of the LENM bytes: rejected or still a valid model, never a crash.
    std::mt19937 rng(22);
    int refused = 0;
    for (int i = 0; i < 2000; ++i) {
        aligned_buffer b = good;
        const std::uint64_t size = get_u64(b.data() + entry_of(good, k_lenm) + 16);
        b.data()[lenm_off + rng() % size] ^= static_cast<unsigned char>(1u << (rng() % 8));
        reseal(b);
        nemf::model q;
        if (!nemf::model::create(b.data(), b.size(), q)) ++refused;
    }
    CHECK(refused > 0);
}
