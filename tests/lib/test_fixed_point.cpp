// The integer-only decoder (fixed_point.hpp, weights_format.md §10).
//
//  * Bit-exactness against nemf_tools.fixed's reference evaluator: every int32 head output of every
//    case equals the reference's. The same test binary runs on x86-64 and, cross-built, under qemu on
//    aarch64 (tools/run_tests.sh stage 5), against the same golden files: equal to the reference on
//    both means equal bits on both. Committed fixtures (small model, int8 and int16 weights) and files
//    generated during the run from the shipped model (fixed_point_tests.cmake).
//  * Accuracy of the integer path against the float decoder on the same blob (shipped model).
//  * FXPT validation: corrupt fields are refused with bad_fixed_point, never read.
//  * API errors.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "nemf/fixed_point.hpp"
#include "nemf/nemf.hpp"
#include "test_support.hpp"
#include "decode_support.hpp"

using namespace nemf_test;

namespace {

constexpr std::uint32_t kind_fxpt = nemf::blob_layout::kind_fixed_point;

void reseal(aligned_buffer& b) { put_u32(b.data() + 24, nemf::blob_checksum(b.data(), get_u64(b.data() + 16))); }

// nemf_tools.fixed's golden file "NFXG" v1: per case z_l, z_g (int16), t (int32 Q24), then the local
// and global head outputs (int32) of every t.
struct fixed_case {
    std::vector<std::int16_t> z_l, z_g;
    std::vector<std::int32_t> t, local, global;
};
struct fixed_golden {
    std::uint32_t frames = 0, local_out = 0, global_out = 0;
    std::vector<fixed_case> cases;
};

bool read_fixed_golden(const std::string& path, fixed_golden& g) {
    aligned_buffer b;
    if (!read_file(path, b) || b.size() < 32) return false;
    const unsigned char* p = b.data();
    if (std::memcmp(p, "NFXG", 4) != 0 || get_u32(p + 4) != 1) return false;
    const std::uint32_t cases = get_u32(p + 8), frames = get_u32(p + 12), zl = get_u32(p + 16), zg = get_u32(p + 20);
    g.frames = frames;
    g.local_out = get_u32(p + 24);
    g.global_out = get_u32(p + 28);
    std::size_t off = 32;
    const std::size_t per_case = 2 * (zl + zg) + 4 * frames + 4 * std::size_t{frames} * (g.local_out + g.global_out);
    if (b.size() != 32 + cases * per_case) return false;
    for (std::uint32_t c = 0; c < cases; ++c) {
        fixed_case fc;
        fc.z_l.resize(zl);
        fc.z_g.resize(zg);
        fc.t.resize(frames);
        fc.local.resize(std::size_t{frames} * g.local_out);
        fc.global.resize(std::size_t{frames} * g.global_out);
        auto take = [&](void* dst, std::size_t n) {
            if (n) std::memcpy(dst, p + off, n);
            off += n;
        };
        take(fc.z_l.data(), 2 * zl);
        take(fc.z_g.data(), 2 * zg);
        take(fc.t.data(), 4 * frames);
        take(fc.local.data(), 4 * fc.local.size());
        take(fc.global.data(), 4 * fc.global.size());
        g.cases.push_back(std::move(fc));
    }
    return true;
}

nemf::result create(const aligned_buffer& b, nemf::model& m) { return nemf::model::create(b.data(), b.size(), m); }

// Runs every golden case through fixed::bind / fixed::decode_job; returns the number of int32
// outputs that differ from the reference (and checks there were outputs at all).
std::size_t mismatches_against_golden(const std::string& blob_path, const std::string& golden_path) {
    aligned_buffer blob;
    REQUIRE_MESSAGE(read_file(blob_path, blob), "missing ", blob_path);
    fixed_golden g;
    REQUIRE_MESSAGE(read_fixed_golden(golden_path, g), "missing or malformed ", golden_path);
    nemf::model m;
    const nemf::result r = create(blob, m);
    REQUIRE_MESSAGE(r.ok(), r.message);
    REQUIRE(m.has_fixed_point());
    REQUIRE(g.local_out == m.arch().local_out);
    REQUIRE(!g.cases.empty());
    std::vector<unsigned char> binding_mem(nemf::fixed::binding_size_bytes(m));
    std::vector<unsigned char> ws(nemf::fixed::workspace_size_bytes(m));
    std::vector<std::int32_t> local(m.arch().local_out), global(m.arch().global_out + 1);
    std::size_t bad = 0, compared = 0;
    for (const fixed_case& c : g.cases) {
        nemf::fixed::binding b;
        const nemf::result br = nemf::fixed::bind(m, c.z_l.data(), c.z_l.size(), c.z_g.data(), c.z_g.size(),
                                                  binding_mem.data(), binding_mem.size(), b);
        REQUIRE_MESSAGE(br.ok(), br.message);
        for (std::size_t f = 0; f < c.t.size(); ++f) {
            REQUIRE(nemf_test::fixed_heads_one(b, c.t[f], ws.data(), ws.size(), local.data(),
                                              g.global_out ? global.data() : nullptr) == nemf::status::ok);
            for (std::uint32_t o = 0; o < g.local_out; ++o, ++compared)
                if (local[o] != c.local[f * g.local_out + o]) {
                    if (bad < 5) MESSAGE("t ", c.t[f], " local ", o, ": ", local[o], " != reference ", c.local[f * g.local_out + o]);
                    ++bad;
                }
            for (std::uint32_t o = 0; o < g.global_out; ++o, ++compared)
                if (global[o] != c.global[f * g.global_out + o]) {
                    if (bad < 5) MESSAGE("t ", c.t[f], " global ", o, ": ", global[o], " != reference ", c.global[f * g.global_out + o]);
                    ++bad;
                }
        }
        // One fixed::decode_job over all of the case's t: in passes of 1 (the minimal workspace), of 5 (a
        // remainder pass and the kernels' partial frame blocks) and of every frame at once.
        const std::size_t n = c.t.size();
        for (std::size_t pass : {std::size_t{1}, std::size_t{5}, n}) {
            CAPTURE(pass);
            std::vector<unsigned char> bws(pass == 1 ? nemf::fixed::workspace_size_bytes(m) : nemf::fixed::batch_workspace_size_bytes(m, pass));
            std::vector<std::int32_t> bl(n * g.local_out), bg(n * g.global_out + 1);
            REQUIRE(nemf_test::fixed_heads_clip(b, c.t.data(), n, bws.data(), bws.size(), bl.data(),
                                                    g.global_out ? bg.data() : nullptr) == nemf::status::ok);
            std::size_t batch_bad = 0;
            for (std::size_t k = 0; k < n * g.local_out; ++k) batch_bad += bl[k] != c.local[k];
            for (std::size_t k = 0; k < n * g.global_out; ++k) batch_bad += bg[k] != c.global[k];
            compared += n * (g.local_out + g.global_out);
            if (batch_bad) MESSAGE("decode_job, passes of ", pass, ": ", batch_bad, " outputs differ from the reference");
            bad += batch_bad;
        }
    }
    CHECK(compared > 0);
    MESSAGE(blob_path, ": ", compared, " int32 outputs compared");
    return bad;
}

}  // namespace

TEST_CASE("fixed point: the small int8 and int16 fixtures decode to the reference's exact bits") {
    CHECK(mismatches_against_golden(fixture_path("small_v2_int8_fxpt.nemf"), fixture_path("small_v2_int8_fxpt.fxgolden")) == 0);
    CHECK(mismatches_against_golden(fixture_path("small_v2_int16_fxpt.nemf"), fixture_path("small_v2_int16_fxpt.fxgolden")) == 0);
}

TEST_CASE("fixed point generated: the shipped model (int8, int16) decodes to the reference's exact bits") {
    for (const char* name : {"fixed_default_int8", "fixed_default_int16"}) {
        CAPTURE(name);
        CHECK(mismatches_against_golden(generated_path((std::string(name) + ".nemf").c_str()),
                                        generated_path((std::string(name) + ".fxgolden").c_str())) == 0);
    }
}

namespace {
// Mean and max angle (degrees) between the local head's rows-6D rotations of the integer path and of
// the float decoder (field.hpp's decode_job) on `reference`, over a 128-frame grid and a few latents.
// float_mean_deg: the same for the float decoder on the fixed blob's own (int8 / int16) weights, for comparison.
void integer_against_float(const std::string& fixed_path, const std::string& reference_path, double& mean_deg, double& max_deg,
                           double& float_mean_deg) {
    aligned_buffer fb, rb;
    REQUIRE(read_file(fixed_path, fb));
    REQUIRE(read_file(reference_path, rb));
    nemf::model fm, rm;
    REQUIRE(create(fb, fm).ok());
    REQUIRE(create(rb, rm).ok());
    const nemf::architecture& a = fm.arch();
    std::vector<unsigned char> fbm(nemf::fixed::binding_size_bytes(fm)), fws(nemf::fixed::workspace_size_bytes(fm));
    std::vector<unsigned char> rbm(nemf::binding_size_bytes(rm)), rws(nemf::workspace_size_bytes(rm));
    std::vector<unsigned char> qbm(nemf::binding_size_bytes(fm));
    std::vector<float> zl(a.z_l_size), zg(a.z_g_size), lf(a.local_out), gf(a.global_out), lq(a.local_out), gq(a.global_out);
    std::vector<std::int16_t> zlq(a.z_l_size), zgq(a.z_g_size);
    std::vector<std::int32_t> li(a.local_out), gi(a.global_out);
    const std::int32_t sz = nemf::fixed::latent_exponent(fm), so = nemf::fixed::head_exponent(fm, nemf::head_id::local);
    std::uint32_t seed = 12345;
    auto normal = [&]() {  // Box-Muller over a small LCG: the latents need not match any other test's
        auto u = [&]() {
            seed = seed * 1664525u + 1013904223u;
            return (static_cast<double>(seed >> 8) + 0.5) / 16777216.0;
        };
        return static_cast<float>(std::sqrt(-2.0 * std::log(u())) * std::cos(6.283185307179586 * u()));
    };
    double sum = 0, qsum = 0;
    std::size_t n = 0;
    max_deg = 0;
    auto angle_deg = [](const float* a6, const float* b6) {
        float Ra[9], Rb[9];
        nemf::rot::matrix_from_6d(a6, Ra);
        nemf::rot::matrix_from_6d(b6, Rb);
        double tr = 0;  // trace(Ra^T Rb)
        for (int q = 0; q < 9; ++q) tr += double(Ra[q]) * Rb[q];
        return std::acos(std::fmax(-1.0, std::fmin(1.0, (tr - 1) / 2))) * 57.29577951308232;
    };
    for (int c = 0; c < 3; ++c) {
        for (std::uint32_t k = 0; k < a.z_l_size; ++k) {
            zlq[k] = static_cast<std::int16_t>(std::lround(normal() * (1 << sz)));
            zl[k] = static_cast<float>(nemf::fixed::to_double(zlq[k], sz));  // the same latent in both paths
        }
        for (std::uint32_t k = 0; k < a.z_g_size; ++k) {
            zgq[k] = static_cast<std::int16_t>(std::lround(normal() * (1 << sz)));
            zg[k] = static_cast<float>(nemf::fixed::to_double(zgq[k], sz));
        }
        nemf::fixed::binding fbind;
        nemf::latent_binding rbind, qbind;
        REQUIRE(nemf::bind(fm, zl.data(), zl.size(), zg.data(), zg.size(), qbm.data(), qbm.size(), qbind).ok());
        REQUIRE(nemf::fixed::bind(fm, zlq.data(), zlq.size(), zgq.data(), zgq.size(), fbm.data(), fbm.size(), fbind).ok());
        REQUIRE(nemf::bind(rm, zl.data(), zl.size(), zg.data(), zg.size(), rbm.data(), rbm.size(), rbind).ok());
        for (std::int64_t k = 0; k < a.clip_length; ++k) {
            const std::int32_t tq = nemf::fixed::frame_to_t(fm, k);
            REQUIRE(nemf_test::fixed_heads_one(fbind, tq, fws.data(), fws.size(), li.data(), gi.data()) == nemf::status::ok);
            const float t = static_cast<float>(nemf::fixed::to_double(tq, nemf::fixed::t_exponent));
            REQUIRE(nemf_test::heads_one(rbind, t, rws.data(), rws.size(), lf.data(), gf.data()) == nemf::status::ok);
            REQUIRE(nemf_test::heads_one(qbind, t, rws.data(), rws.size(), lq.data(), gq.data()) == nemf::status::ok);
            for (std::uint32_t j = 0; j + 6 <= a.local_out; j += 6) {
                float d6i[6], d6f[6];
                double norm = 0;
                for (int q = 0; q < 6; ++q) {
                    d6i[q] = static_cast<float>(nemf::fixed::to_double(li[j + q], so));
                    d6f[q] = lf[j + q];
                    norm += double(d6f[q]) * d6f[q];
                }
                if (norm < 1e-12) continue;  // constant-zero channels (the root's)
                const double ang = angle_deg(d6i, d6f);
                sum += ang;
                qsum += angle_deg(&lq[j], d6f);
                ++n;
                if (ang > max_deg) max_deg = ang;
            }
        }
    }
    REQUIRE(n > 0);
    mean_deg = sum / double(n);
    float_mean_deg = qsum / double(n);
}
}  // namespace

TEST_CASE("fixed point generated: accuracy against the f32 decoder on the shipped model") {
    const std::string f32 = std::string(NEMF_SOURCE_DIR) + "/models/default.nemf";
    double mean8 = 0, max8 = 0, mean16 = 0, max16 = 0, float8 = 0, float16 = 0;
    integer_against_float(generated_path("fixed_default_int8.nemf"), f32, mean8, max8, float8);
    integer_against_float(generated_path("fixed_default_int16.nemf"), f32, mean16, max16, float16);
    MESSAGE("integer-only path vs f32, joint rotations: int8 weights mean ", mean8, " max ", max8,
            " deg; int16 weights mean ", mean16, " max ", max16, " deg (float decoder on the same weights: int8 ",
            float8, ", int16 ", float16, " deg)");
    // The storage-precision goals (int8 <= 0.5 deg, int16 <= 0.05 deg), here with integer
    // activations, LayerNorm and PE on top of the weight rounding.
    CHECK(mean8 <= 0.5);
    CHECK(mean16 <= 0.05);
}

#ifdef NEMF_PRECISION_DIR
// Known shortfall, as for the float decoder's int8 weights (test_precision.cpp): the random
// weights of the paper-size model give some nearly degenerate 6D outputs, which dominate the mean.
TEST_CASE("fixed point paper: int8 integer-only path against f32 on the paper-size model (not gating)" * doctest::may_fail()) {
    double mean8 = 0, max8 = 0, float8 = 0;
    integer_against_float(generated_path("fixed_paper_int8.nemf"), std::string(NEMF_PRECISION_DIR) + "/paper_dense.nemf",
                          mean8, max8, float8);
    MESSAGE("paper model, integer-only path vs f32, joint rotations: int8 weights mean ", mean8, " max ", max8,
            " deg (float decoder on the same weights: ", float8, " deg)");
    CHECK(mean8 <= 0.5);
}
#endif

TEST_CASE("fixed point: frame_to_t and the fixed-point helpers") {
    aligned_buffer b;
    REQUIRE(read_file(fixture_path("small_v2_int8_fxpt.nemf"), b));
    nemf::model m;
    REQUIRE(create(b, m).ok());
    CHECK(nemf::fixed::frame_to_t(m, 0) == -(1 << 24));
    CHECK(nemf::fixed::frame_to_t(m, 64) == 0);  // clip_length 128
    CHECK(nemf::fixed::frame_to_t(m, 1, 2) == -(1 << 24) + (1 << 24) / 128);
    CHECK(nemf::fixed::frame_to_t(m, 1, 0) == 0);  // bad denominator
    for (std::uint64_t v : {0ull, 1ull, 2ull, 3ull, 4ull, 15ull, 16ull, 17ull, 1ull << 40, (1ull << 62) + 12345, ~0ull}) {
        const std::uint64_t r = nemf::fixed::isqrt(v);
        CHECK(r * r <= v);                // r < 2^32: no overflow
        CHECK(v / (r + 1) < r + 1);       // (r + 1)^2 > v without computing it
    }
    CHECK(nemf::fixed::div_round(7, 2) == 4);
    CHECK(nemf::fixed::div_round(-7, 2) == -4);
    CHECK(nemf::fixed::round_shift(-3, 1) == -1);  // -1.5 rounds half up
    // The polynomial sine against std::sin over a full turn.
    double worst = 0;
    for (std::uint32_t k = 0; k < 4096; ++k) {
        const std::uint32_t phase = k * (1u << 20) + 12345u;
        const double s = nemf::fixed::to_double(nemf::fixed::sin_turns(phase), 30);
        worst = std::fmax(worst, std::fabs(s - std::sin(double(phase) / 4294967296.0 * 6.283185307179586)));
    }
    CHECK(worst < 1e-7);
}

TEST_CASE("fixed point: API errors") {
    aligned_buffer b, plain;
    REQUIRE(read_file(fixture_path("small_v2_int8_fxpt.nemf"), b));
    REQUIRE(read_file(fixture_path("small_v2_int8.nemf"), plain));
    nemf::model m, pm;
    REQUIRE(create(b, m).ok());
    REQUIRE(create(plain, pm).ok());
    CHECK_FALSE(pm.has_fixed_point());
    CHECK(nemf::fixed::binding_size_bytes(pm) == 0);
    std::vector<std::int16_t> zl(m.arch().z_l_size, 100), zg(m.arch().z_g_size, -100);
    std::vector<unsigned char> mem(nemf::fixed::binding_size_bytes(m) + 4), ws(nemf::fixed::workspace_size_bytes(m));
    nemf::fixed::binding fb;
    CHECK(nemf::fixed::bind(pm, zl.data(), zl.size(), zg.data(), zg.size(), mem.data(), mem.size(), fb).code == nemf::status::bad_fixed_point);
    CHECK(nemf::fixed::bind(m, zl.data(), zl.size() - 1, zg.data(), zg.size(), mem.data(), mem.size(), fb).code == nemf::status::bad_latent_size);
    CHECK(nemf::fixed::bind(m, nullptr, zl.size(), zg.data(), zg.size(), mem.data(), mem.size(), fb).code == nemf::status::null_argument);
    CHECK(nemf::fixed::bind(m, zl.data(), zl.size(), zg.data(), zg.size(), mem.data() + 1, mem.size() - 1, fb).code == nemf::status::misaligned_buffer);
    CHECK(nemf::fixed::bind(m, zl.data(), zl.size(), zg.data(), zg.size(), mem.data(), 8, fb).code == nemf::status::buffer_too_small);
    std::vector<std::int32_t> local(m.arch().local_out), global(m.arch().global_out);
    CHECK(nemf_test::fixed_heads_one(fb, 0, ws.data(), ws.size(), local.data(), global.data()) == nemf::status::binding_mismatch);
    REQUIRE(nemf::fixed::bind(m, zl.data(), zl.size(), zg.data(), zg.size(), mem.data(), mem.size(), fb).ok());
    CHECK(fb.is_bound_to(m));
    CHECK(nemf_test::fixed_heads_one(fb, 0, ws.data(), ws.size() - 1, local.data(), global.data()) == nemf::status::buffer_too_small);
    CHECK(nemf_test::fixed_heads_one(fb, 0, nullptr, ws.size(), local.data(), global.data()) == nemf::status::null_argument);
    CHECK(nemf_test::fixed_heads_one(fb, 0, ws.data(), ws.size(), nullptr, global.data()) == nemf::status::null_argument);
    // Extreme t and latents saturate instead of overflowing (UBSan stage checks there is no UB).
    for (std::int32_t t : {INT32_MIN, INT32_MAX, 0, -(1 << 24)}) {
        CHECK(nemf_test::fixed_heads_one(fb, t, ws.data(), ws.size(), local.data(), global.data()) == nemf::status::ok);
    }
    std::vector<std::int16_t> zmax(m.arch().z_l_size, 32767), zmin(m.arch().z_g_size, -32768);
    REQUIRE(nemf::fixed::bind(m, zmax.data(), zmax.size(), zmin.data(), zmin.size(), mem.data(), mem.size(), fb).ok());
    CHECK(nemf_test::fixed_heads_one(fb, INT32_MAX, ws.data(), ws.size(), local.data(), nullptr) == nemf::status::ok);
    // The batched call: the same checks, and nothing to do for no frames.
    const std::int32_t ts[3] = {0, 1 << 20, -(1 << 23)};
    std::vector<std::int32_t> local3(3 * m.arch().local_out);
    CHECK(nemf_test::fixed_heads_clip(fb, ts, 3, ws.data(), ws.size() - 1, local3.data(), nullptr) == nemf::status::buffer_too_small);
    CHECK(nemf_test::fixed_heads_clip(fb, nullptr, 3, ws.data(), ws.size(), local3.data(), nullptr) == nemf::status::null_argument);
    CHECK(nemf_test::fixed_heads_clip(fb, ts, 0, nullptr, 0, nullptr, nullptr) == nemf::status::ok);
    CHECK(nemf_test::fixed_heads_clip(fb, ts, 3, ws.data(), ws.size(), local3.data(), nullptr) == nemf::status::ok);
    CHECK(nemf::fixed::batch_workspace_size_bytes(m, 1000) == nemf::fixed::batch_workspace_size_bytes(m, 128));
    CHECK(nemf::fixed::batch_workspace_size_bytes(m, 0) == nemf::fixed::workspace_size_bytes(m));
    CHECK(nemf::fixed::batch_workspace_size_bytes(pm, 4) == 0);
    // A workspace at an odd address works (the call aligns it).
    std::vector<unsigned char> ws2(ws.size() + 1);
    CHECK(nemf_test::fixed_heads_one(fb, 0, ws2.data() + 1, ws.size(), local.data(), nullptr) == nemf::status::ok);
}

TEST_CASE("fixed point: corrupt FXPT sections are refused") {
    aligned_buffer orig;
    REQUIRE(read_file(fixture_path("small_v2_int8_fxpt.nemf"), orig));
    const std::uint64_t s = section_offset(orig, kind_fxpt);
    REQUIRE(s != 0);
    const std::uint32_t L = get_u32(orig.data() + s);
    const std::uint64_t layer0 = s + 32, layer1 = s + 32 + 32, heads = s + 32 + 32ull * L;
    struct edit {
        const char* what;
        std::uint64_t at;
        int width;  // 1 or 4 bytes
        std::uint32_t value;
        nemf::status expect;
    };
    const std::uint32_t mult0 = get_u32(orig.data() + layer0 + 12), shift0 = get_u32(orig.data() + layer0 + 16);
    const edit edits[] = {
        {"num_layers", s, 4, L + 1, nemf::status::bad_fixed_point},
        {"latent exponent", s + 8, 4, 15, nemf::status::bad_fixed_point},
        {"record size", s + 12, 4, 16, nemf::status::bad_fixed_point},
        {"flags", s + 20, 4, 1, nemf::status::bad_fixed_point},
        {"in exponent", layer0, 1, 15, nemf::status::bad_fixed_point},
        {"pre-norm exponent", layer0 + 1, 1, 31, nemf::status::bad_fixed_point},
        {"negative out exponent", layer0 + 2, 1, 0xFF, nemf::status::bad_fixed_point},
        {"pre-shift", layer0 + 3, 1, 41, nemf::status::bad_fixed_point},
        {"reserved byte", layer0 + 5, 1, 1, nemf::status::bad_fixed_point},
        {"eps", layer0 + 8, 4, 0, nemf::status::bad_fixed_point},
        {"array offset past the end", layer0 + 12, 4, 0x7FFFFFF0u, nemf::status::bad_fixed_point},
        {"misaligned array", layer0 + 16, 4, shift0 + 2, nemf::status::bad_fixed_point},
        {"array inside the records", layer0 + 12, 4, 32, nemf::status::bad_fixed_point},
        {"exponent chain broken", layer1, 1, static_cast<std::uint32_t>(orig.data()[layer0 + 2]) ^ 1u, nemf::status::bad_fixed_point},
        {"zero shift", s + shift0, 4, 0, nemf::status::bad_fixed_point},
        {"shift above 62", s + shift0, 4, 63, nemf::status::bad_fixed_point},
        {"negative multiplier", s + mult0, 4, 0x80000000u, nemf::status::bad_fixed_point},
        {"head in exponent", heads, 1, 15, nemf::status::bad_fixed_point},
        {"head array", heads + 4, 4, 0xFFFFFFFFu, nemf::status::bad_fixed_point},
    };
    for (const edit& e : edits) {
        CAPTURE(e.what);
        aligned_buffer b = orig;
        if (e.width == 1) b.data()[e.at] = static_cast<unsigned char>(e.value);
        else put_u32(b.data() + e.at, e.value);
        reseal(b);
        nemf::model m;
        const nemf::result r = create(b, m);
        CHECK(r.code == e.expect);
        CHECK_FALSE(m.valid());
        CHECK(std::strlen(r.message) > 0);
    }
    // Truncated section: the section table says it is shorter than its records.
    {
        aligned_buffer b = orig;
        const std::uint32_t n = get_u32(b.data() + 28);
        const std::uint64_t table = get_u64(b.data() + 32);
        for (std::uint32_t i = 0; i < n; ++i)
            if (get_u32(b.data() + table + 32 * i) == kind_fxpt) put_u64(b.data() + table + 32 * i + 16, 40);
        reseal(b);
        nemf::model m;
        CHECK(create(b, m).code == nemf::status::bad_fixed_point);
    }
}
