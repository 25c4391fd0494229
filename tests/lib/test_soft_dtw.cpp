// soft_dtw.hpp: values and gradients against the PyTorch autograd reference (nemf_tools.soft_dtw,
// tests/fixtures/soft_dtw.golden), against central finite differences, the gamma -> 0 limit (DTW), and
// the refusals of bad arguments.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include "nemf/soft_dtw.hpp"
#include "test_support.hpp"

namespace {

struct golden_case {
    std::uint32_t n = 0, m = 0, dim = 0;
    double gamma = 0;
    std::vector<double> x, y;
    double sdtw = 0, div = 0;
    std::vector<double> sdtw_gx, sdtw_gy, div_gx, div_gy;
};

std::vector<double> read_line(std::istream& in) {
    std::string line;
    std::getline(in, line);
    std::istringstream s(line);
    std::vector<double> v;
    double d;
    while (s >> d) v.push_back(d);
    return v;
}

std::vector<golden_case> read_golden() {
    std::ifstream in(nemf_test::fixture_path("soft_dtw.golden"));
    std::string magic;
    int version = 0, count = 0;
    in >> magic >> version >> count;
    REQUIRE(magic == "NSDG");
    REQUIRE(version == 1);
    REQUIRE(count > 0);
    std::string rest;
    std::getline(in, rest);
    std::vector<golden_case> cases(static_cast<std::size_t>(count));
    for (auto& c : cases) {
        const auto head = read_line(in);
        REQUIRE(head.size() == 4);
        c.n = static_cast<std::uint32_t>(head[0]);
        c.m = static_cast<std::uint32_t>(head[1]);
        c.dim = static_cast<std::uint32_t>(head[2]);
        c.gamma = head[3];
        c.x = read_line(in);
        c.y = read_line(in);
        const auto v0 = read_line(in);
        c.sdtw_gx = read_line(in);
        c.sdtw_gy = read_line(in);
        const auto v1 = read_line(in);
        c.div_gx = read_line(in);
        c.div_gy = read_line(in);
        REQUIRE(v0.size() == 1);
        REQUIRE(v1.size() == 1);
        c.sdtw = v0[0];
        c.div = v1[0];
        REQUIRE(c.x.size() == std::size_t(c.n) * c.dim);
        REQUIRE(c.y.size() == std::size_t(c.m) * c.dim);
        REQUIRE(c.sdtw_gx.size() == c.x.size());
        REQUIRE(c.div_gy.size() == c.y.size());
    }
    return cases;
}

// max |a - b| / max |b| over the vector (relative to the reference's largest entry).
template <class Real>
double rel_error(const std::vector<Real>& a, const std::vector<double>& b) {
    REQUIRE(a.size() == b.size());
    double err = 0, scale = 0;
    for (std::size_t i = 0; i < a.size(); ++i) {
        err = std::max(err, std::fabs(double(a[i]) - b[i]));
        scale = std::max(scale, std::fabs(b[i]));
    }
    return scale > 0 ? err / scale : err;
}

double rel_error(double a, double b) { return std::fabs(a - b) / std::max(std::fabs(b), 1e-300); }

template <class Real>
void check_against_golden(double tolerance) {
    for (const auto& c : read_golden()) {
        CAPTURE(c.n);
        CAPTURE(c.m);
        CAPTURE(c.dim);
        CAPTURE(c.gamma);
        const std::vector<Real> x(c.x.begin(), c.x.end()), y(c.y.begin(), c.y.end());
        std::vector<Real> ws(nemf::soft_dtw_divergence_workspace_count(c.n, c.m));
        std::vector<Real> gx(x.size()), gy(y.size());
        Real v = 0;
        const Real gamma = static_cast<Real>(c.gamma);
        REQUIRE(nemf::soft_dtw(x.data(), c.n, y.data(), c.m, c.dim, gamma, ws.data(), ws.size(), &v, gx.data(), gy.data()));
        CHECK(rel_error(double(v), c.sdtw) <= tolerance);
        CHECK(rel_error(gx, c.sdtw_gx) <= tolerance);
        CHECK(rel_error(gy, c.sdtw_gy) <= tolerance);
        REQUIRE(nemf::soft_dtw_divergence(x.data(), c.n, y.data(), c.m, c.dim, gamma, ws.data(), ws.size(), &v,
                                          gx.data(), gy.data()));
        // D is a difference of nearby terms: its error is relative to the terms it cancels.
        CHECK(std::fabs(double(v) - c.div) <= tolerance * std::max(std::fabs(c.sdtw), std::fabs(c.div)));
        CHECK(rel_error(gx, c.div_gx) <= tolerance);
        CHECK(rel_error(gy, c.div_gy) <= tolerance);
    }
}

double dtw(const std::vector<double>& x, std::uint32_t n, const std::vector<double>& y, std::uint32_t m, std::uint32_t dim) {
    const double inf = std::numeric_limits<double>::infinity();
    std::vector<double> R((n + 1) * std::size_t(m + 1), inf);
    R[0] = 0;
    for (std::uint32_t i = 1; i <= n; ++i)
        for (std::uint32_t j = 1; j <= m; ++j) {
            double d = 0;
            for (std::uint32_t k = 0; k < dim; ++k) d += std::pow(x[(i - 1) * dim + k] - y[(j - 1) * dim + k], 2);
            R[i * (m + 1) + j] = d + std::min({R[(i - 1) * (m + 1) + j - 1], R[(i - 1) * (m + 1) + j], R[i * (m + 1) + j - 1]});
        }
    return R[n * (m + 1) + m];
}

}  // namespace

TEST_CASE("soft_dtw: values and gradients match the PyTorch autograd reference (float64 within 1e-5, float32 within 1e-4)") {
    check_against_golden<double>(1e-5);
    check_against_golden<float>(1e-4);
}

TEST_CASE("soft_dtw: gradients match central finite differences, both sequences, sdtw and the divergence") {
    for (const auto& c : read_golden()) {
        CAPTURE(c.n);
        CAPTURE(c.m);
        std::vector<double> ws(nemf::soft_dtw_divergence_workspace_count(c.n, c.m));
        for (int divergence = 0; divergence < 2; ++divergence) {
            auto eval = [&](const std::vector<double>& x, const std::vector<double>& y, double* gx, double* gy) {
                double v = 0;
                const auto r = divergence
                    ? nemf::soft_dtw_divergence(x.data(), c.n, y.data(), c.m, c.dim, c.gamma, ws.data(), ws.size(), &v, gx, gy)
                    : nemf::soft_dtw(x.data(), c.n, y.data(), c.m, c.dim, c.gamma, ws.data(), ws.size(), &v, gx, gy);
                REQUIRE(r);
                return v;
            };
            std::vector<double> gx(c.x.size()), gy(c.y.size());
            eval(c.x, c.y, gx.data(), gy.data());
            const double h = 1e-6;
            double scale = 0;
            for (double g : gx) scale = std::max(scale, std::fabs(g));
            for (double g : gy) scale = std::max(scale, std::fabs(g));
            for (int which = 0; which < 2; ++which) {
                const auto& base = which ? c.y : c.x;
                const auto& grad = which ? gy : gx;
                for (std::size_t k = 0; k < base.size(); ++k) {
                    auto plus = base, minus = base;
                    plus[k] += h;
                    minus[k] -= h;
                    const double fd = which ? (eval(c.x, plus, nullptr, nullptr) - eval(c.x, minus, nullptr, nullptr)) / (2 * h)
                                            : (eval(plus, c.y, nullptr, nullptr) - eval(minus, c.y, nullptr, nullptr)) / (2 * h);
                    CHECK(std::fabs(fd - grad[k]) <= 1e-6 * std::max(scale, 1.0));
                }
            }
        }
    }
}

TEST_CASE("soft_dtw: tends to DTW from below as gamma -> 0, within (n + m - 1) gamma log 3") {
    for (const auto& c : read_golden()) {
        CAPTURE(c.n);
        CAPTURE(c.m);
        const double exact = dtw(c.x, c.n, c.y, c.m, c.dim);
        std::vector<double> ws(nemf::soft_dtw_workspace_count(c.n, c.m));
        double previous_gap = std::numeric_limits<double>::infinity();
        for (double gamma : {1.0, 0.1, 0.01, 0.001, 1e-5}) {
            CAPTURE(gamma);
            double v = 0;
            REQUIRE(nemf::soft_dtw(c.x.data(), c.n, c.y.data(), c.m, c.dim, gamma, ws.data(), ws.size(), &v));
            const double gap = exact - v;
            CHECK(gap >= -1e-12 * exact);
            CHECK(gap <= (c.n + c.m - 1) * gamma * std::log(3.0) + 1e-12 * exact);
            CHECK(gap <= previous_gap + 1e-12 * exact);
            previous_gap = gap;
        }
        CHECK(previous_gap <= 1e-4 * std::max(exact, 1.0));
    }
}

TEST_CASE("soft_dtw: the divergence of a sequence with itself is 0 and its gradient vanishes") {
    const auto c = read_golden().front();
    std::vector<double> ws(nemf::soft_dtw_divergence_workspace_count(c.n, c.n));
    std::vector<double> gx(c.x.size(), 7.0), gy(c.x.size(), 7.0);
    double v = 1;
    REQUIRE(nemf::soft_dtw_divergence(c.x.data(), c.n, c.x.data(), c.n, c.dim, c.gamma, ws.data(), ws.size(), &v,
                                      gx.data(), gy.data()));
    CHECK(v == 0.0);
    for (std::size_t k = 0; k < gx.size(); ++k) {
        CHECK(std::fabs(gx[k]) <= 1e-12);
        CHECK(std::fabs(gy[k]) <= 1e-12);
    }
}

TEST_CASE("soft_dtw: bad arguments are refused with a code and a message, and nothing is written") {
    const std::vector<float> x = {0.f, 1.f, 2.f, 3.f}, y = {1.f, 1.f, 2.f, 2.f, 0.f, 0.f};
    std::vector<float> ws(nemf::soft_dtw_divergence_workspace_count(2, 3));
    float v = 42.f;
    std::vector<float> gx(4, 5.f);
    auto expect = [&](nemf::result r, nemf::status code) {
        CHECK(r.code == code);
        CHECK(std::string(r.message).find("soft_dtw") == 0);
        CHECK(v == 42.f);
        CHECK(gx[0] == 5.f);
    };
    expect(nemf::soft_dtw<float>(nullptr, 2, y.data(), 3, 2, 0.1f, ws.data(), ws.size(), &v, gx.data()), nemf::status::null_argument);
    expect(nemf::soft_dtw<float>(x.data(), 2, y.data(), 3, 2, 0.1f, ws.data(), ws.size(), nullptr, gx.data()), nemf::status::null_argument);
    expect(nemf::soft_dtw<float>(x.data(), 2, y.data(), 3, 2, 0.1f, nullptr, ws.size(), &v, gx.data()), nemf::status::null_argument);
    expect(nemf::soft_dtw<float>(x.data(), 0, y.data(), 3, 2, 0.1f, ws.data(), ws.size(), &v, gx.data()), nemf::status::bad_argument);
    expect(nemf::soft_dtw<float>(x.data(), 2, y.data(), 3, 0, 0.1f, ws.data(), ws.size(), &v, gx.data()), nemf::status::bad_argument);
    expect(nemf::soft_dtw<float>(x.data(), 2, y.data(), 3, 2, 0.f, ws.data(), ws.size(), &v, gx.data()), nemf::status::bad_argument);
    expect(nemf::soft_dtw<float>(x.data(), 2, y.data(), 3, 2, -1.f, ws.data(), ws.size(), &v, gx.data()), nemf::status::bad_argument);
    expect(nemf::soft_dtw<float>(x.data(), 2, y.data(), 3, 2, std::nanf(""), ws.data(), ws.size(), &v, gx.data()), nemf::status::bad_argument);
    expect(nemf::soft_dtw<float>(x.data(), 2, y.data(), 3, 2, 0.1f, ws.data(), nemf::soft_dtw_workspace_count(2, 3) - 1, &v, gx.data()),
           nemf::status::buffer_too_small);
    // The divergence needs room for its self terms (3 x 3 here), more than sdtw(x, y) alone.
    expect(nemf::soft_dtw_divergence<float>(x.data(), 2, y.data(), 3, 2, 0.1f, ws.data(), nemf::soft_dtw_workspace_count(2, 3), &v, gx.data()),
           nemf::status::buffer_too_small);
    auto bad = y;
    bad[3] = std::nanf("");
    expect(nemf::soft_dtw<float>(x.data(), 2, bad.data(), 3, 2, 0.1f, ws.data(), ws.size(), &v, gx.data()), nemf::status::non_finite_input);
    bad[3] = std::numeric_limits<float>::infinity();
    expect(nemf::soft_dtw_divergence<float>(x.data(), 2, bad.data(), 3, 2, 0.1f, ws.data(), ws.size(), &v, gx.data()),
           nemf::status::non_finite_input);
    CHECK(nemf::soft_dtw_workspace_count(128, 128) == 4 * 128 * 128);
    CHECK(nemf::soft_dtw_workspace_count(0xFFFFFFFFu, 0xFFFFFFFFu) == 0);  // 3 n m overflows size_t: refused
    volatile std::uint32_t huge = 0xFFFFFFFFu;  // not a constant: the compiler would warn about the loops it guards
    expect(nemf::soft_dtw<float>(x.data(), huge, y.data(), huge, 2, 0.1f, ws.data(), ws.size(), &v, gx.data()),
           nemf::status::bad_argument);
}

TEST_CASE("soft_dtw: the calls are noexcept") {
    const double* p = nullptr;
    double* q = nullptr;
    static_assert(noexcept(nemf::soft_dtw(p, 1, p, 1, 1, 0.1, q, 0, q, q, q)), "noexcept");
    static_assert(noexcept(nemf::soft_dtw_divergence(p, 1, p, 1, 1, 0.1, q, 0, q, q, q)), "noexcept");
    static_assert(noexcept(nemf::soft_dtw_workspace_count(1, 1)), "noexcept");
    CHECK(nemf::soft_dtw(p, 1, p, 1, 1, 0.1, q, 0, q).code == nemf::status::null_argument);
}
