// Proves that bind and per-frame decode never touch the heap: every allocation function of this
// process (operator new in all forms, malloc, calloc, realloc, aligned_alloc, posix_memalign) is
// counted, and the counter must not move across the calls. Built without sanitizers, which
// replace the allocator themselves.
#include <doctest/doctest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>
#include <string>
#include <vector>

#include "nemf/nemf.hpp"
#include "nemf/solver.hpp"
#include "nemf/renavigate.hpp"
#include "nemf/inbetween.hpp"
#include "pose_clip.hpp"
#include "test_support.hpp"
#include "decode_support.hpp"

namespace {
std::atomic<long> g_allocations{0};
}

extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
void __libc_free(void*);

void* malloc(std::size_t n) {
    g_allocations.fetch_add(1, std::memory_order_relaxed);
    return __libc_malloc(n);
}
void* calloc(std::size_t n, std::size_t k) {
    g_allocations.fetch_add(1, std::memory_order_relaxed);
    return __libc_calloc(n, k);
}
void* realloc(void* p, std::size_t n) {
    g_allocations.fetch_add(1, std::memory_order_relaxed);
    return __libc_realloc(p, n);
}
void* aligned_alloc(std::size_t a, std::size_t n) {
    g_allocations.fetch_add(1, std::memory_order_relaxed);
    return __libc_memalign(a, n);
}
int posix_memalign(void** out, std::size_t a, std::size_t n) {
    g_allocations.fetch_add(1, std::memory_order_relaxed);
    *out = __libc_memalign(a, n);
    return *out ? 0 : 12;
}
void free(void* p) { __libc_free(p); }
}

void* operator new(std::size_t n) {
    g_allocations.fetch_add(1, std::memory_order_relaxed);
    if (void* p = __libc_malloc(n ? n : 1)) return p;
    std::abort();
}
void* operator new[](std::size_t n) { return operator new(n); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
    g_allocations.fetch_add(1, std::memory_order_relaxed);
    return __libc_malloc(n ? n : 1);
}
void* operator new[](std::size_t n, const std::nothrow_t& t) noexcept { return operator new(n, t); }
void* operator new(std::size_t n, std::align_val_t a) {
    g_allocations.fetch_add(1, std::memory_order_relaxed);
    if (void* p = __libc_memalign(static_cast<std::size_t>(a), n ? n : 1)) return p;
    std::abort();
}
void* operator new[](std::size_t n, std::align_val_t a) { return operator new(n, a); }
void operator delete(void* p) noexcept { __libc_free(p); }
void operator delete[](void* p) noexcept { __libc_free(p); }
void operator delete(void* p, std::size_t) noexcept { __libc_free(p); }
void operator delete[](void* p, std::size_t) noexcept { __libc_free(p); }
void operator delete(void* p, std::align_val_t) noexcept { __libc_free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { __libc_free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { __libc_free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { __libc_free(p); }

TEST_CASE("the counter sees allocations") {
    const long before = g_allocations.load();
    std::vector<int>* v = new std::vector<int>(100);
    void* p = std::malloc(10);
    std::free(p);
    delete v;
    CHECK(g_allocations.load() - before >= 3);
}

TEST_CASE("model::create, bind and decode_frame make no heap allocation") {
    nemf_test::aligned_buffer bytes;
    REQUIRE(nemf_test::read_file(nemf_test::fixture_path("small_v1.nemf"), bytes));
    // All caller memory is set up before counting starts.
    nemf::model m;
    std::vector<float> z_l(16, 0.25f), z_g(8, -0.5f), local(144), global(6);
    std::vector<float> binding(4096);
    nemf_test::aligned_buffer ws(65536);
    std::vector<glm::mat3> rots(24), locals(24);
    std::vector<glm::quat> quats(24);
    std::vector<glm::vec3> pos(24);
    glm::mat3 root;

    // Nothing but library calls between the two counter reads (no doctest macros either).
    const long before = g_allocations.load();
    const nemf::result r = nemf::model::create(bytes.data(), bytes.size(), m);
    const bool sizes_fit = nemf::binding_size_bytes(m) <= binding.size() * 4 && nemf::workspace_size_bytes(m) <= ws.size();
    nemf::latent_binding b;
    const nemf::result rb = nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), binding.data(), binding.size() * 4, b);
    nemf::frame_outputs out;
    out.local_head = local.data();
    out.global_head = global.data();
    out.joint_rotations = rots.data();
    out.local_rotations = locals.data();
    out.local_quaternions = quats.data();
    out.positions = pos.data();
    out.root_orientation = &root;
    int ok = 0;
    for (int i = 0; i < 300; ++i)
        ok += nemf::decode_frame(b, nemf::frame_to_t(m, i * 0.7), ws.data(), ws.size(), out) == nemf::status::ok;
    const long during = g_allocations.load() - before;
    CHECK(r.ok());
    CHECK(sizes_fit);
    CHECK(rb.ok());
    CHECK(ok == 300);
    CHECK(during == 0);
}

TEST_CASE("the integer-only decoder (single and batched) makes no heap allocation") {
    nemf_test::aligned_buffer bytes;
    REQUIRE(nemf_test::read_file(nemf_test::fixture_path("small_v2_int8_fxpt.nemf"), bytes));
    nemf::model m;
    std::vector<std::int16_t> z_l(16, 1000), z_g(8, -2000);
    std::vector<std::int32_t> binding(4096), local(144), global(6), tb(50), local_b(50 * 144), global_b(50 * 6);
    std::vector<unsigned char> ws(65536);

    const long before = g_allocations.load();
    const nemf::result r = nemf::model::create(bytes.data(), bytes.size(), m);
    nemf::fixed::binding b;
    const nemf::result rb = nemf::fixed::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), binding.data(),
                                              binding.size() * 4, b);
    int ok = 0;
    for (std::int64_t i = 0; i < 300; ++i)
        ok += nemf_test::fixed_heads_one(b, nemf::fixed::frame_to_t(m, i, 3), ws.data(), ws.size(), local.data(),
                                        global.data()) == nemf::status::ok;
    for (std::int64_t i = 0; i < 50; ++i) tb[i] = nemf::fixed::frame_to_t(m, i, 2);
    for (int k = 0; k < 3; ++k)  // 50 frames in passes of as many as the 64 KB workspace holds
        ok += nemf_test::fixed_heads_clip(b, tb.data(), tb.size(), ws.data(), ws.size(), local_b.data(),
                                              global_b.data()) == nemf::status::ok;
    const long during = g_allocations.load() - before;
    CHECK(r.ok());
    CHECK(rb.ok());
    CHECK(ok == 303);
    CHECK(during == 0);
}

TEST_CASE("the batched decode calls make no heap allocation") {
    nemf_test::aligned_buffer bytes;
    REQUIRE(nemf_test::read_file(nemf_test::fixture_path("small_v1.nemf"), bytes));
    nemf::model m;
    REQUIRE(nemf::model::create(bytes.data(), bytes.size(), m).ok());
    constexpr std::size_t frames = 200;  // two passes of the 128-frame workspace
    std::vector<float> z_l(16, 0.25f), z_g(8, -0.5f), t(frames), local(frames * 144), global(frames * 6);
    std::vector<float> z_l2(16, -0.5f), z_g2(8, 0.25f);  // the second character's latents
    for (std::size_t i = 0; i < frames; ++i) t[i] = nemf::frame_to_t(m, double(i) * 0.7);
    std::vector<float> binding(2 * 4096);
    nemf_test::aligned_buffer ws(nemf::batch_workspace_size_bytes(m, 128));
    std::vector<glm::mat3> rots(frames * 24), locals(frames * 24), root(frames);
    std::vector<glm::quat> quats(frames * 24);
    std::vector<glm::vec3> pos(frames * 24);
    nemf::latent_binding b[2], who[frames];
    REQUIRE(nemf::binding_size_bytes(m) <= 4096 * 4);
    nemf::frame_outputs out;
    out.local_head = local.data();
    out.global_head = global.data();
    out.joint_rotations = rots.data();
    out.local_rotations = locals.data();
    out.local_quaternions = quats.data();
    out.positions = pos.data();
    out.root_orientation = root.data();

    const long before = g_allocations.load();
    bool ok = nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), binding.data(), 4096 * 4, b[0]).ok();
    ok = ok && nemf::bind(m, z_l2.data(), z_l2.size(), z_g2.data(), z_g2.size(), binding.data() + 4096, 4096 * 4,
                          b[1]).ok();
    for (std::size_t i = 0; i < frames; ++i) who[i] = b[i % 2];
    const std::size_t ws_bytes = nemf::batch_workspace_size_bytes(m, 128);
    ok = ok && nemf_test::frames_clip(b[0], t.data(), frames, ws.data(), ws_bytes, out) == nemf::status::ok;
    ok = ok && nemf_test::frames_characters(who, t.data(), frames, ws.data(), ws_bytes, out) == nemf::status::ok;
    ok = ok && nemf_test::heads_clip(b[0], t.data(), frames, ws.data(), ws_bytes, local.data(), global.data()) ==
                   nemf::status::ok;
    ok = ok && nemf_test::heads_characters(who, t.data(), frames, ws.data(), ws_bytes, local.data(), nullptr) ==
                   nemf::status::ok;
    ok = ok && nemf_test::frames_clip(b[1], t.data() + 50, 100, ws.data(), ws_bytes,
                                   nemf::frame_outputs_at(out, m.arch(), 50)) == nemf::status::ok;
    // Small jobs (one pass of 4 or 16 frames, of 16 or 3 characters).
    ok = ok && nemf_test::frames_clip(b[0], t.data(), 4, ws.data(), ws_bytes, out) == nemf::status::ok;
    ok = ok && nemf_test::frames_characters(who, t.data(), 16, ws.data(), ws_bytes, out) == nemf::status::ok;
    ok = ok && nemf_test::heads_characters(who, t.data(), 3, ws.data(), ws_bytes, local.data(), global.data()) ==
                   nemf::status::ok;
    const long during = g_allocations.load() - before;
    CHECK(ok);
    CHECK(during == 0);
}

TEST_CASE("the batched calls with 8-bit dynamic activations make no heap allocation") {
    nemf_test::aligned_buffer bytes;
    REQUIRE(nemf_test::read_file(nemf_test::fixture_path("small_v2_int8.nemf"), bytes));
    nemf::model m;
    REQUIRE(nemf::model::create(bytes.data(), bytes.size(), m).ok());
    const nemf::architecture& a = m.arch();
    constexpr std::size_t frames = 200;
    std::vector<float> z_l(a.z_l_size, 0.25f), z_g(a.z_g_size, -0.5f), t(frames), local(frames * a.local_out),
        global(frames * a.global_out), binding(nemf::binding_size_bytes(m) / 4);
    for (std::size_t i = 0; i < frames; ++i) t[i] = nemf::frame_to_t(m, double(i) * 0.7);
    const std::size_t ws_bytes = nemf::batch_workspace_size_bytes(m, 128);
    nemf_test::aligned_buffer ws(ws_bytes);
    std::vector<glm::mat3> locals(frames * a.num_joints);
    std::vector<glm::vec3> pos(frames * a.num_joints);
    nemf::frame_outputs out;
    out.local_rotations = locals.data();
    out.positions = pos.data();
    nemf::decode_options dyn;
    dyn.activations = nemf::activation_arithmetic::dynamic_int8;
    nemf::latent_binding b;

    const long before = g_allocations.load();
    bool ok = nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), binding.data(), binding.size() * 4, b).ok();
    ok = ok && nemf_test::frames_clip(b, t.data(), frames, ws.data(), ws_bytes, out, dyn) == nemf::status::ok;
    ok = ok && nemf_test::heads_clip(b, t.data(), frames, ws.data(), ws_bytes, local.data(), global.data(), dyn) ==
                   nemf::status::ok;
    const long during = g_allocations.load() - before;
    CHECK(ok);
    CHECK(during == 0);
}

TEST_CASE("encode makes no heap allocation") {
    nemf_test::aligned_buffer bytes;
    REQUIRE(nemf_test::read_file(nemf_test::generated_path("encoders.nemf"), bytes));
    nemf::model m;
    REQUIRE(nemf::model::create(bytes.data(), bytes.size(), m).ok());
    const nemf::encoder_program& lp = m.encoder(nemf::encoder_id::local);
    const nemf::encoder_program& gp = m.encoder(nemf::encoder_id::global);
    REQUIRE(lp.present);
    REQUIRE(gp.present);
    std::vector<float> xl(std::size_t{lp.input_channels} * lp.input_frames, 0.2f);
    std::vector<float> xg(std::size_t{gp.input_channels} * gp.input_frames, -0.1f);
    std::vector<float> mu_l(lp.output_size), mu_g(gp.output_size);
    nemf_test::aligned_buffer wl(nemf::encoder_workspace_size_bytes(m, nemf::encoder_id::local));
    nemf_test::aligned_buffer wg(nemf::encoder_workspace_size_bytes(m, nemf::encoder_id::global));

    const long before = g_allocations.load();
    const nemf::status a = nemf::encode(m, nemf::encoder_id::local, xl.data(), xl.size(), wl.data(), wl.size(), mu_l.data());
    const nemf::status b = nemf::encode(m, nemf::encoder_id::global, xg.data(), xg.size(), wg.data(), wg.size(), mu_g.data());
    const long during = g_allocations.load() - before;
    CHECK(a == nemf::status::ok);
    CHECK(b == nemf::status::ok);
    CHECK(during == 0);
}


TEST_CASE("the motion front end (encoder_features, encode_window, the window sampler, reconstruct_clip) makes no heap allocation") {
    nemf_test::aligned_buffer bytes;
    REQUIRE(nemf_test::read_file(std::string(NEMF_SOURCE_DIR) + "/models/default.nemf", bytes));
    nemf::model m;
    REQUIRE(nemf::model::create(bytes.data(), bytes.size(), m).ok());
    const std::uint32_t J = m.arch().num_joints, T = 200;
    const nemf_test::pose_clip clip = nemf_test::turning_walk(T, J, 30.0f);
    nemf::pose_view v = clip.view();
    std::vector<float> xl(nemf::encoder_input_floats(m, nemf::encoder_id::local)),
        xg(nemf::encoder_input_floats(m, nemf::encoder_id::global)), zl(m.arch().z_l_size), zg(m.arch().z_g_size);
    nemf_test::aligned_buffer fw(nemf::encoder_features_workspace_size_bytes(m)), ew(nemf::encode_window_workspace_size_bytes(m));
    std::uint32_t starts[4] = {};
    const std::uint32_t N = 318;  // 199 model frames at 48 fps
    std::vector<glm::quat> rq(std::size_t{N} * J);
    std::vector<glm::vec3> rt(N), rp(std::size_t{N} * J);
    nemf_test::aligned_buffer rw(nemf::reconstruct_clip_workspace_size_bytes(m, N));

    const long before = g_allocations.load();
    const std::size_t n = nemf::window_starts(T, 128, 64, starts, 4);
    const double w = nemf::window_weight(10.0, 128, 0, n);
    const nemf::result a = nemf::encoder_features(m, v, starts[n - 1], xl.data(), xl.size(), xg.data(), xg.size(), fw.data(), fw.size());
    const nemf::result b = nemf::encode_window(m, v, starts[1], zl.data(), zl.size(), zg.data(), zg.size(), ew.data(), ew.size());
    nemf::clip_span span;
    span.frames = N;
    span.local_rotations = rq.data();
    span.root_translations = rt.data();
    span.positions = rp.data();
    nemf::clip_options co;
    co.fps = 48.0f;
    const nemf::result d = nemf::reconstruct_clip(m, v, co, span, rw.data(), rw.size());
    v.frames = 0;
    const nemf::result c = nemf::encode_window(m, v, 0, zl.data(), zl.size(), zg.data(), zg.size(), ew.data(), ew.size());
    const long during = g_allocations.load() - before;
    CHECK(d.ok());
    CHECK(n == 3);
    CHECK(w == 1.0);
    CHECK(a.ok());
    CHECK(b.ok());
    CHECK(c.code == nemf::status::bad_argument);
    CHECK(during == 0);
}

TEST_CASE("direct: direct_latents (the in-betweening encoders) makes no heap allocation") {
    // The model with LENM / GENM that tests/lib/inbetween_tests.cmake makes (nemf_tools.direct on the shipped model).
    const char* dir = std::getenv("NEMF_DIRECT_WORK");
    REQUIRE_MESSAGE(dir != nullptr, "NEMF_DIRECT_WORK is not set (run through ctest: no_allocation_in_direct)");
    nemf_test::aligned_buffer bytes;
    REQUIRE(nemf_test::read_file(std::string(dir) + "/model.nemf", bytes));
    nemf::model m;
    REQUIRE(nemf::model::create(bytes.data(), bytes.size(), m).ok());
    REQUIRE(m.has_inbetween_encoders());
    const std::uint32_t J = m.arch().num_joints, T = 128;
    std::vector<std::uint8_t> observed(T, 1);
    for (std::uint32_t t = 49; t < 79; ++t) observed[t] = 0;
    const nemf_test::pose_clip clip = nemf_test::turning_walk(T, J, 30.0f);
    const nemf::pose_view v = clip.view();
    std::vector<float> zl(m.arch().z_l_size), zg(m.arch().z_g_size);
    nemf_test::aligned_buffer ws(nemf::direct_latents_workspace_size_bytes(m));
    std::vector<std::uint8_t> one(T, 0);
    one[3] = 1;

    const long before = g_allocations.load();
    const nemf::result a = nemf::direct_latents(m, v, observed.data(), zl.data(), zl.size(), zg.data(), zg.size(), ws.data(), ws.size());
    const nemf::result b = nemf::direct_latents(m, v, one.data(), zl.data(), zl.size(), zg.data(), zg.size(), ws.data(), ws.size());
    const long during = g_allocations.load() - before;
    CHECK(a.ok());
    CHECK(b.code == nemf::status::bad_argument);
    CHECK(std::isfinite(zl[0]));
    CHECK(during == 0);
}

TEST_CASE("the latent solver's hot path makes no heap allocation") {
    nemf_test::aligned_buffer bytes;
    REQUIRE(nemf_test::read_file(std::string(NEMF_SOURCE_DIR) + "/models/default.nemf", bytes));
    nemf::model m;
    REQUIRE(nemf::model::create(bytes.data(), bytes.size(), m).ok());
    const nemf::architecture& a = m.arch();
    const std::uint32_t F = 64, J = a.num_joints;
    std::vector<float> zl(a.z_l_size, 0.3f), zg(a.z_g_size, -0.2f), gl(a.z_l_size), gg(a.z_g_size);
    std::vector<float> lr(F * J * 9), ro(F * 9), tr(F * 3), pos(F * J * 3), log(64);
    std::vector<std::uint8_t> observed(F, 1);
    for (std::uint32_t f = 20; f < 40; ++f) observed[f] = 0;
    nemf_test::aligned_buffer ws(nemf::solver_workspace_size_bytes(m, F));
    nemf::motion_span s{F, J, lr.data(), ro.data(), tr.data(), pos.data()};
    const float anchor[3] = {0, 0, 0};
    nemf::solver_options opt;
    opt.max_iterations = 20;
    opt.energy_log = log.data();
    opt.energy_log_capacity = 64;
    nemf::solver_report rep;
    float e = 0.0f;

    const long before = g_allocations.load();
    const bool decoded = nemf::decode_window(m, zl.data(), zg.data(), 0, anchor, ws.data(), ws.size(), s).ok();
    for (float& x : zl) x = -x;  // start somewhere else
    const bool energy = nemf::latent_energy(m, nemf::as_view(s), observed.data(), opt.weights, zl.data(), zg.data(), ws.data(),
                                            ws.size(), e, gl.data(), gg.data()).ok();
    const bool solved = nemf::solve_latents(m, nemf::as_view(s), observed.data(), opt, zl.data(), zg.data(), ws.data(),
                                            ws.size(), rep).ok();
    const long during = g_allocations.load() - before;
    CHECK(decoded);
    CHECK(energy);
    CHECK(solved);
    CHECK(rep.iterations == 20);
    CHECK(during == 0);
}

TEST_CASE("soft-DTW and its divergence (values and gradients) make no heap allocation") {
    const std::uint32_t n = 128, m = 96, dim = 66;
    std::vector<float> x(std::size_t{n} * dim), y(std::size_t{m} * dim);
    for (std::size_t i = 0; i < x.size(); ++i) x[i] = 0.01f * static_cast<float>(i % 97);
    for (std::size_t i = 0; i < y.size(); ++i) y[i] = 0.01f * static_cast<float>(i % 89);
    std::vector<float> ws(nemf::soft_dtw_divergence_workspace_count(n, m)), gx(x.size()), gy(y.size());
    float a = 0, b = 0;

    const long before = g_allocations.load();
    const nemf::result ra = nemf::soft_dtw(x.data(), n, y.data(), m, dim, 0.1f, ws.data(), ws.size(), &a, gx.data(), gy.data());
    const nemf::result rb =
        nemf::soft_dtw_divergence(x.data(), n, y.data(), m, dim, 0.1f, ws.data(), ws.size(), &b, gx.data(), gy.data());
    const long during = g_allocations.load() - before;
    CHECK(ra.ok());
    CHECK(rb.ok());
    CHECK(std::isfinite(a));
    CHECK(std::isfinite(b));
    CHECK(during == 0);
}

TEST_CASE("re-navigating (features, energy, Adam) makes no heap allocation") {
    nemf_test::aligned_buffer bytes;
    REQUIRE(nemf_test::read_file(std::string(NEMF_SOURCE_DIR) + "/models/default.nemf", bytes));
    nemf::model m;
    REQUIRE(nemf::model::create(bytes.data(), bytes.size(), m).ok());
    const nemf::architecture& a = m.arch();
    const std::uint32_t F = 48, J = a.num_joints;
    std::vector<float> zl(a.z_l_size, 0.3f), zg(a.z_g_size, -0.2f), gl(a.z_l_size), gg(a.z_g_size);
    std::vector<float> lr(F * J * 9), ro(F * 9), tr(F * 3), pos(F * J * 3), canon(F * J * 3), cosines(F), path(F * 3, 0.0f);
    for (std::uint32_t f = 0; f < F; ++f) path[3 * f] = 0.04f * static_cast<float>(f);
    nemf_test::aligned_buffer dws(nemf::decode_window_size_bytes(m, F));
    nemf_test::aligned_buffer ws(nemf::renavigate_workspace_size_bytes(m, F, F));
    nemf::motion_span s{F, J, lr.data(), ro.data(), tr.data(), pos.data()};
    const float anchor[3] = {0, 0, 0};
    nemf::renavigate_options opt;
    opt.max_iterations = 5;
    nemf::solver_report rep;
    float e = 0.0f;

    const long before = g_allocations.load();
    const bool decoded = nemf::decode_window(m, zl.data(), zg.data(), 0, anchor, dws.data(), dws.size(), s).ok();
    const bool features = nemf::renavigate_features(m, nemf::as_view(s), canon.data(), cosines.data()).ok();
    const nemf::renavigate_reference ref{F, canon.data(), cosines.data()};
    for (float& x : zl) x = -x;
    const bool energy = nemf::renavigate_energy(m, path.data(), F, ref, opt, zl.data(), zg.data(), ws.data(), ws.size(), e,
                                                gl.data(), gg.data()).ok();
    const bool solved = nemf::renavigate(m, path.data(), F, ref, opt, zl.data(), zg.data(), ws.data(), ws.size(), rep).ok();
    const long during = g_allocations.load() - before;
    CHECK(decoded);
    CHECK(features);
    CHECK(energy);
    CHECK(solved);
    CHECK(rep.iterations == 5);
    CHECK(during == 0);
}
