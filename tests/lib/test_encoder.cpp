// Tests of include/nemf/encoder.hpp and of encoder-program validation: golden mu against the PyTorch
// reference (authors' encoder structure, scaled down), argument checks, malformed programs.
#include <doctest/doctest.h>

#include <cfloat>
#include <cmath>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

#include "nemf/nemf.hpp"
#include "test_support.hpp"

using nemf_test::aligned_buffer;
using nemf_test::put_u32;
using nemf_test::section_offset;

namespace {

struct encoder_golden_case {
    std::vector<float> local_features, mu_l, global_features, mu_g;
};
struct encoder_golden {
    std::uint32_t local_frames = 0, local_channels = 0, z_l = 0, global_frames = 0, global_channels = 0, z_g = 0;
    std::vector<encoder_golden_case> cases;
};

bool read_encoder_golden(const std::string& path, encoder_golden& g) {
    aligned_buffer b;
    if (!nemf_test::read_file(path, b)) return false;
    nemf_test::byte_reader r(b.data(), b.size());
    std::uint32_t magic = 0, version = 0, n = 0;
    if (!r.u32(magic) || std::memcmp(&magic, "NMFE", 4) != 0 || !r.u32(version) || version != 1 || !r.u32(n)) return false;
    if (!r.u32(g.local_frames) || !r.u32(g.local_channels) || !r.u32(g.z_l) || !r.u32(g.global_frames) ||
        !r.u32(g.global_channels) || !r.u32(g.z_g))
        return false;
    g.cases.resize(n);
    for (auto& c : g.cases)
        if (!r.floats(c.local_features, std::size_t{g.local_frames} * g.local_channels) || !r.floats(c.mu_l, g.z_l) ||
            !r.floats(c.global_features, std::size_t{g.global_frames} * g.global_channels) || !r.floats(c.mu_g, g.z_g))
            return false;
    return r.at_end();
}

struct encoder_model {
    aligned_buffer bytes;
    nemf::model model;
    encoder_model() {
        REQUIRE(nemf_test::read_file(nemf_test::generated_path("encoders.nemf"), bytes));
        const nemf::result r = nemf::model::create(bytes.data(), bytes.size(), model);
        REQUIRE_MESSAGE(r.ok(), r.message);
    }
};

}  // namespace

TEST_CASE("golden encoders: mu matches the PyTorch reference") {
    encoder_model em;
    const nemf::model& m = em.model;
    encoder_golden g;
    REQUIRE(read_encoder_golden(nemf_test::generated_path("encoders.encgolden"), g));
    const nemf::encoder_program& lp = m.encoder(nemf::encoder_id::local);
    const nemf::encoder_program& gp = m.encoder(nemf::encoder_id::global);
    REQUIRE(lp.present);
    REQUIRE(gp.present);
    CHECK(lp.input_channels == g.local_channels);
    CHECK(lp.input_frames == g.local_frames);
    CHECK(gp.input_channels == g.global_channels);
    CHECK(lp.output_size == m.arch().z_l_size);
    CHECK(gp.output_size == m.arch().z_g_size);

    aligned_buffer ws_l(nemf::encoder_workspace_size_bytes(m, nemf::encoder_id::local));
    aligned_buffer ws_g(nemf::encoder_workspace_size_bytes(m, nemf::encoder_id::global));
    std::vector<float> mu_l(g.z_l), mu_g(g.z_g);
    double err_l = 0, err_g = 0, mag_l = 0;
    for (const auto& c : g.cases) {
        REQUIRE(nemf::encode(m, nemf::encoder_id::local, c.local_features.data(), c.local_features.size(), ws_l.data(),
                             ws_l.size(), mu_l.data()) == nemf::status::ok);
        REQUIRE(nemf::encode(m, nemf::encoder_id::global, c.global_features.data(), c.global_features.size(),
                             ws_g.data(), ws_g.size(), mu_g.data()) == nemf::status::ok);
        // Plain comparisons: aarch64 g++ 12 -O3 crashes vectorising a std::fmax reduction here.
        for (std::uint32_t i = 0; i < g.z_l; ++i) {
            const double d = std::fabs(double(mu_l[i]) - c.mu_l[i]), a = std::fabs(double(c.mu_l[i]));
            if (d > err_l) err_l = d;
            if (a > mag_l) mag_l = a;
        }
        for (std::uint32_t i = 0; i < g.z_g; ++i) {
            const double d = std::fabs(double(mu_g[i]) - c.mu_g[i]);
            if (d > err_g) err_g = d;
        }
    }
    MESSAGE("encoders: " << g.cases.size() << " windows of " << g.local_frames << " frames; max |mu_l error| = " << err_l
                         << " (values up to " << mag_l << "), max |mu_g error| = " << err_g);
    CHECK(err_l <= 1e-4);
    CHECK(err_g <= 1e-4);
}

TEST_CASE("encode checks its arguments") {
    encoder_model em;
    const nemf::model& m = em.model;
    const nemf::encoder_program& lp = m.encoder(nemf::encoder_id::local);
    std::vector<float> x(std::size_t{lp.input_channels} * lp.input_frames, 0.1f), mu(lp.output_size);
    aligned_buffer ws(nemf::encoder_workspace_size_bytes(m, nemf::encoder_id::local));
    CHECK(nemf::encode(m, nemf::encoder_id::local, x.data(), x.size(), ws.data(), ws.size(), mu.data()) == nemf::status::ok);
    CHECK(nemf::encode(m, nemf::encoder_id::local, x.data(), x.size() - 1, ws.data(), ws.size(), mu.data()) ==
          nemf::status::bad_argument);
    CHECK(nemf::encode(m, nemf::encoder_id::local, x.data(), x.size(), ws.data(), ws.size() - 200, mu.data()) ==
          nemf::status::buffer_too_small);
    x[17] = std::nanf("");
    CHECK(nemf::encode(m, nemf::encoder_id::local, x.data(), x.size(), ws.data(), ws.size(), mu.data()) ==
          nemf::status::non_finite_input);

    // The committed decoder-only fixture has no encoders.
    aligned_buffer small;
    REQUIRE(nemf_test::read_file(nemf_test::fixture_path("small_v1.nemf"), small));
    nemf::model plain;
    REQUIRE(nemf::model::create(small.data(), small.size(), plain).ok());
    CHECK_FALSE(plain.encoder(nemf::encoder_id::local).present);
    CHECK(nemf::encoder_workspace_size_bytes(plain, nemf::encoder_id::local) == 0);
    CHECK(nemf::encode(plain, nemf::encoder_id::local, x.data(), x.size(), ws.data(), ws.size(), mu.data()) ==
          nemf::status::bad_argument);
}

TEST_CASE("malformed encoder programs are refused with bad_encoder or shape_mismatch") {
    encoder_model em;
    const std::uint64_t lenc = section_offset(em.bytes, nemf::blob_layout::kind_local_encoder);
    REQUIRE(lenc != 0);
    auto edit = [&](std::size_t at, std::uint32_t value) {
        aligned_buffer b = em.bytes;
        put_u32(b.data() + lenc + at, value);
        nemf::model m;
        nemf::validate_options o;
        o.verify_checksum = false;
        return nemf::model::create(b.data(), b.size(), m, o);
    };
    const std::size_t op0 = 32, op1 = 32 + 48;  // first op: conv1d, second: group_norm
    CHECK(edit(16, 5).code == nemf::status::bad_encoder);          // output_size != z_l
    CHECK(edit(8, 9).code == nemf::status::bad_encoder);           // 9 buffers
    CHECK(edit(op0 + 0, 99).code == nemf::status::bad_encoder);    // unknown opcode
    CHECK(edit(op0 + 4, 3).code == nemf::status::bad_encoder);     // reads an unwritten buffer
    CHECK(edit(op0 + 8, 0).code == nemf::status::bad_encoder);     // conv in place
    CHECK(edit(op0 + 12, 70000).code == nemf::status::bad_encoder);  // tensor index out of range
    CHECK(edit(op0 + 12, 0).code == nemf::status::shape_mismatch);   // a decoder tensor as conv weight
    CHECK(edit(op0 + 20, 0).code == nemf::status::bad_encoder);    // stride 0
    CHECK(edit(op0 + 32, 2).code == nemf::status::bad_encoder);    // padding mode 2
    CHECK(edit(op1 + 20, 7).code == nemf::status::bad_encoder);    // 7 groups do not divide 96 channels
    CHECK(edit(op1 + 24, 1).code == nemf::status::bad_encoder);    // unused parameter set
    CHECK(edit(op0 + 0, 10).code == nemf::status::bad_encoder);    // linear_out before the end
    const nemf::result r = edit(op0 + 4, 3);
    CHECK(std::string(r.message).find("LENC") != std::string::npos);
}

TEST_CASE("encode resolves the ops from the blob: bytes changed after create give invalid_model, not a bad read") {
    encoder_model em;
    const std::uint64_t lenc = section_offset(em.bytes, nemf::blob_layout::kind_local_encoder);
    REQUIRE(lenc != 0);
    aligned_buffer b = em.bytes;
    nemf::model m;
    REQUIRE(nemf::model::create(b.data(), b.size(), m).ok());
    const nemf::encoder_program& lp = m.encoder(nemf::encoder_id::local);
    std::vector<float> x(std::size_t{lp.input_channels} * lp.input_frames, 0.1f), mu(lp.output_size);
    aligned_buffer ws(nemf::encoder_workspace_size_bytes(m, nemf::encoder_id::local));
    CHECK(nemf::encode(m, nemf::encoder_id::local, x.data(), x.size(), ws.data(), ws.size(), mu.data()) == nemf::status::ok);
    const std::size_t op0 = 32, op1 = 32 + 48;
    for (const auto& change : {std::pair<std::size_t, std::uint32_t>{op0 + 0, 99},   // unknown opcode
                               {op0 + 12, 70000},                                    // tensor index out of range
                               {op1 + 4, 7}}) {                                      // a buffer that does not exist
        aligned_buffer c = b;
        nemf::model mc;
        REQUIRE(nemf::model::create(c.data(), c.size(), mc).ok());
        put_u32(c.data() + lenc + change.first, change.second);
        CHECK(nemf::encode(mc, nemf::encoder_id::local, x.data(), x.size(), ws.data(), ws.size(), mu.data()) ==
              nemf::status::invalid_model);
    }
}

// detail::encoder_conv1d computes interior frames (every tap inside the row) without the bounds test, with
// unrolled loops for 1- and 4-tap kernels at strides 1 and 2. Every output must equal the plain sum over taps
// in k order with the padding rules of weights_format.md §7 (zero or PyTorch reflect), for any kernel, stride
// and padding, including rows shorter than the kernel's reach: to the rounding of the sum, since the compiler
// may fuse the multiply-adds of one loop and not of the other (GCC 12 for aarch64 does: the values differ in
// the last bit there; on x86-64 with -march=native they are equal), so within (n + 2) ulp of the sum of the
// terms' magnitudes, n the terms summed; a wrong tap or padding rule is off by a whole term.
TEST_CASE("encoder conv1d: the interior fast path equals the bounds-checked sum for every shape") {
    std::uint32_t seed = 12345u;
    auto uniform = [&seed] {
        seed = seed * 1664525u + 1013904223u;
        return static_cast<float>(seed >> 8) / 8388608.0f - 1.0f;
    };
    int cases = 0;
    for (std::uint32_t K : {1u, 2u, 3u, 4u, 5u})
        for (std::uint32_t S : {1u, 2u, 3u})
            for (std::uint32_t T : {1u, 2u, 3u, 7u, 16u, 33u})
                for (std::uint32_t pad : {0u, 1u, 2u})
                    for (bool reflect : {false, true}) {
                        if (reflect && pad >= T) continue;  // reflect needs pad < T (§7)
                        if (T + 2 * pad < K) continue;      // no output frame
                        nemf::encoder_op_info op;
                        op.op = nemf::encoder_op::conv1d;
                        op.in_channels = 3;
                        op.out_channels = 2;
                        op.in_frames = T;
                        op.kernel = K;
                        op.stride = S;
                        op.pad_left = pad;
                        op.pad_right = pad;
                        op.reflect = reflect;
                        op.out_frames = (T + 2 * pad - K) / S + 1;
                        std::vector<float> w(std::size_t{op.out_channels} * op.in_channels * K), b(op.out_channels),
                            x(std::size_t{op.in_channels} * T);
                        for (float& v : w) v = uniform();
                        for (float& v : b) v = uniform();
                        for (float& v : x) v = uniform();
                        op.weight = w.data();
                        op.bias = b.data();
                        std::vector<float> y(std::size_t{op.out_channels} * op.out_frames, -7.0f), ref(y.size()),
                            mag(y.size());
                        nemf::detail::encoder_conv1d(op, x.data(), y.data());
                        for (std::uint32_t o = 0; o < op.out_channels; ++o)
                            for (std::uint32_t t = 0; t < op.out_frames; ++t) {
                                float r = b[o];
                                double m = std::fabs(double(b[o]));
                                for (std::uint32_t i = 0; i < op.in_channels; ++i) {
                                    float acc = 0.0f;
                                    for (std::uint32_t k = 0; k < K; ++k) {
                                        long s = long(t) * long(S) - long(pad) + long(k);
                                        if (s < 0 || s >= long(T)) {
                                            if (!reflect) continue;
                                            s = s < 0 ? -s : 2 * (long(T) - 1) - s;
                                        }
                                        const float term = w[(std::size_t{o} * op.in_channels + i) * K + k] * x[std::size_t{i} * T + std::size_t(s)];
                                        acc += term;
                                        m += std::fabs(double(term));
                                    }
                                    r += acc;
                                }
                                ref[std::size_t{o} * op.out_frames + t] = r;
                                mag[std::size_t{o} * op.out_frames + t] = static_cast<float>(m);
                            }
                        for (std::size_t n = 0; n < y.size(); ++n) {
                            INFO("K " << K << " stride " << S << " T " << T << " pad " << pad << " reflect " << reflect
                                      << " output " << n);
                            const double bound = double(op.in_channels * K + 2) * double(FLT_EPSILON) * double(mag[n]);
                            REQUIRE(std::fabs(double(y[n]) - double(ref[n])) <= bound);
                        }
                        ++cases;
                    }
    CHECK(cases > 300);
}
