// nemf: Neural Motion Fields runtime (umbrella header).
//
//   nemf::model m;                         // view over caller-owned blob bytes
//   nemf::result r = nemf::model::create(bytes, size, m);
//   nemf::latent_binding b;                // per-clip constants in caller memory
//   r = nemf::bind(m, z_l, m.arch().z_l_size, z_g, m.arch().z_g_size, mem, nemf::binding_size_bytes(m), b);
//   nemf::decode_frame(b, nemf::seconds_to_t(m, 0.5), ws, nemf::workspace_size_bytes(m), outputs);
#pragma once

#include "nemf/version.hpp"
#include "nemf/error.hpp"
#include "nemf/blob.hpp"
#include "nemf/kernels.hpp"
#include "nemf/layers.hpp"
#include "nemf/rotations.hpp"
#include "nemf/skeleton.hpp"
#include "nemf/field.hpp"
#include "nemf/fixed_point.hpp"
#include "nemf/encoder.hpp"
