// nemf: Neural Motion Fields runtime. This umbrella header includes the whole public library:
//
//   nemf::model m;                         // view over caller-owned blob bytes (blob.hpp)
//   nemf::result r = nemf::model::create(bytes, size, m);
//   nemf::latent_binding b;                // per-clip constants in caller memory (field.hpp)
//   r = nemf::bind(m, z_l, m.arch().z_l_size, z_g, m.arch().z_g_size, mem, nemf::binding_size_bytes(m), b);
//   nemf::decode_frame(b, nemf::seconds_to_t(m, 0.5), ws, nemf::workspace_size_bytes(m), outputs);
//
// Many frames or many characters: nemf::decode_job (field.hpp). Latents from poses: motion.hpp (the
// encoders' input features and windows, over encoder.hpp); latents from sparse targets: solver.hpp;
// in-betweening baselines and constraints: inbetween.hpp; the integer-only decoder: fixed_point.hpp.
// The C API is nemf/nemf.h (C99; not included here, docs/c_api.md).
#pragma once

#include "nemf/version.hpp"
#include "nemf/error.hpp"
#include "nemf/memory.hpp"
#include "nemf/precision.hpp"
#include "nemf/blob.hpp"
#include "nemf/kernels.hpp"
#include "nemf/layers.hpp"
#include "nemf/rotations.hpp"
#include "nemf/skeleton.hpp"
#include "nemf/field.hpp"
#include "nemf/field_backward.hpp"
#include "nemf/fixed_point.hpp"
#include "nemf/encoder.hpp"
#include "nemf/solver.hpp"
#include "nemf/inbetween.hpp"
#include "nemf/soft_dtw.hpp"
#include "nemf/renavigate.hpp"
#include "nemf/motion.hpp"
