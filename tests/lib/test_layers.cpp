// Tests of include/nemf/layers.hpp against closed forms computed in double precision.
#include <doctest/doctest.h>

#include <cmath>
#include <random>
#include <vector>

#include "nemf/layers.hpp"

TEST_CASE("positional encoding is interleaved sin/cos of t*2^i, no pi, no raw t") {
    float pe[14];
    const float t = 0.3671875f;
    nemf::layers::positional_encoding(t, 7, pe);
    for (int i = 0; i < 7; ++i) {
        const double f = double(t) * std::ldexp(1.0, i);
        CHECK(pe[2 * i] == doctest::Approx(std::sin(f)).epsilon(1e-6));
        CHECK(pe[2 * i + 1] == doctest::Approx(std::cos(f)).epsilon(1e-6));
    }
    float raw[1];
    nemf::layers::positional_encoding(-2.5f, 0, raw);
    CHECK(raw[0] == -2.5f);
}

TEST_CASE("LayerNorm uses the biased variance and eps inside the square root") {
    std::mt19937 rng(1);
    std::normal_distribution<float> n(0.7f, 2.0f);
    for (std::uint32_t size : {1u, 7u, 64u, 1024u, 1031u}) {
        std::vector<float> x(size), g(size), b(size);
        for (std::uint32_t i = 0; i < size; ++i) x[i] = n(rng), g[i] = n(rng), b[i] = n(rng);
        double mean = 0, var = 0;
        for (float v : x) mean += v;
        mean /= size;
        for (float v : x) var += (v - mean) * (v - mean);
        var /= size;
        std::vector<float> y = x;
        nemf::layers::layer_norm(y.data(), size, g.data(), b.data(), 1e-5f);
        for (std::uint32_t i = 0; i < size; ++i) {
            const double expect = (x[i] - mean) / std::sqrt(var + 1e-5) * g[i] + b[i];
            CHECK(y[i] == doctest::Approx(expect).epsilon(1e-5).scale(1.0));
        }
    }
}

TEST_CASE("dot and dense_accumulate") {
    std::vector<float> w = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12};  // 2 rows x 6 columns
    const float x[3] = {1, -1, 2};
    float y[2] = {0.5f, -0.5f};
    nemf::layers::dense_accumulate(w.data(), 2, 6, 2, x, 3, y);  // columns 2..4
    CHECK(y[0] == doctest::Approx(0.5 + 3 - 4 + 10));
    CHECK(y[1] == doctest::Approx(-0.5 + 9 - 10 + 22));
    std::vector<float> a(1037), b(1037);
    double expect = 0;
    for (std::size_t i = 0; i < a.size(); ++i) {
        a[i] = float(std::sin(double(i))), b[i] = float(std::cos(0.5 * double(i)));
        expect += double(a[i]) * b[i];
    }
    CHECK(nemf::layers::dot(a.data(), b.data(), 1037) == doctest::Approx(expect).epsilon(1e-5));
}

TEST_CASE("ReLU keeps NaN visible") {
    float v[4] = {-1.0f, 2.0f, 0.0f, std::nanf("")};
    nemf::layers::relu(v, 4);
    CHECK(v[0] == 0.0f);
    CHECK(v[1] == 2.0f);
    CHECK(std::isnan(v[3]));
    CHECK_FALSE(nemf::layers::all_finite(v, 4));
}
