# End-to-end test of the nemf command-line tool (run with cmake -P; see tests/CMakeLists.txt).
file(REMOVE_RECURSE ${WORK})
file(MAKE_DIRECTORY ${WORK})

include(${CMAKE_CURRENT_LIST_DIR}/cli_run.cmake)

set(small ${SOURCE}/tests/fixtures/small_v1.nemf)

# info on the paper-size model: its parameter count, computed from the layer shapes.
run(TRUE ${NEMF} info ${GOLDEN}/paper.nemf)
if(NOT last_out MATCHES "parameters +23,151,766\n")
  message(FATAL_ERROR "paper model does not report 23,151,766 parameters")
endif()
if(NOT last_out MATCHES "verified ok")
  message(FATAL_ERROR "info does not report the checksum")
endif()
run(TRUE ${NEMF} info ${small})
if(NOT last_out MATCHES "nemf blob version 1" OR NOT last_out MATCHES "weight matrices f32\n")
  message(FATAL_ERROR "info does not report format v1 and f32 weights for the v1 fixture")
endif()
run(TRUE ${NEMF} info ${SOURCE}/tests/fixtures/small_v3_int8.nemf)
if(NOT last_out MATCHES "nemf blob version 3" OR NOT last_out MATCHES "weight matrices int8\n"
   OR NOT last_out MATCHES "latent columns apart")
  message(FATAL_ERROR "info does not report format v3, int8 weights and the latent columns apart")
endif()
run(TRUE ${NEMF} info ${SOURCE}/tests/fixtures/small_v2_int8_fxpt.nemf)
if(NOT last_out MATCHES "integer-only decoder")
  message(FATAL_ERROR "info does not report the FXPT section")
endif()

# decode with latents, at another frame rate, by duration.
file(WRITE ${WORK}/z.json "{\"z_l\": [0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9,1.0,-0.1,-0.2,-0.3,-0.4,-0.5,-0.6], \"z_g\": [1,0,0,0,0,0,0,-1]}")
run(TRUE ${NEMF} decode ${small} --z ${WORK}/z.json --fps 60 --seconds 0.5 -o ${WORK}/out.json)
run(TRUE ${NEMF} decode ${small} --frames 7 -o ${WORK}/zero.json)
execute_process(COMMAND ${PYTHON} -c [=[
import json, sys
d = json.load(open(sys.argv[1]))
assert len(d["t"]) == 30, len(d["t"])
assert abs(d["t"][1] - (2 * (30 / 60) / 128)  - d["t"][0]) < 1e-6, d["t"][:2]
assert d["t"][0] == -1.0
assert len(d["local"][0]) == 144 and len(d["global"][0]) == 6
assert len(d["rotations"][0]) == 24 and len(d["rotations"][0][0]) == 4
assert len(d["positions"][0]) == 24 and d["positions"][0][0] == [0.0, 0.0, 0.0]
assert d["quaternion_order"] == "wxyz" and d["rotation_space"] == "local"
for q in d["rotations"][3]:
    assert abs(sum(c * c for c in q) - 1) < 1e-5 and q[0] >= 0
z = json.load(open(sys.argv[2]))
assert len(z["t"]) == 7 and z["local"] != d["local"][:7]
print("decode JSON ok")
]=] ${WORK}/out.json ${WORK}/zero.json RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "decode output is wrong")
endif()

# Bad arguments and bad files: a message and a non-zero exit.
run(FALSE ${NEMF})
run(FALSE ${NEMF} info ${WORK}/missing.nemf)
run(FALSE ${NEMF} info ${SOURCE}/tests/fixtures/small_v1.golden)
run(FALSE ${NEMF} decode ${small} -o ${WORK}/x.json)
run(FALSE ${NEMF} decode ${small} --frames 3 --seconds 1 -o ${WORK}/x.json)
run(FALSE ${NEMF} decode ${small} --frames -3 -o ${WORK}/x.json)
run(FALSE ${NEMF} decode ${small} --frames 3 --fps 0 -o ${WORK}/x.json)
file(WRITE ${WORK}/short.json "{\"z_l\": [1, 2]}")
run(FALSE ${NEMF} decode ${small} --z ${WORK}/short.json --frames 3 -o ${WORK}/x.json)
file(WRITE ${WORK}/broken.json "{\"z_l\": [1, 2")
run(FALSE ${NEMF} decode ${small} --z ${WORK}/broken.json --frames 3 -o ${WORK}/x.json)
run(FALSE ${NEMF} decode ${small} --frames 3 -o ${WORK}/no/such/dir/x.json)
execute_process(COMMAND ${PYTHON} -c "import sys; open(sys.argv[2],'wb').write(open(sys.argv[1],'rb').read()[:1000])"
                ${small} ${WORK}/truncated.nemf)
run(FALSE ${NEMF} info ${WORK}/truncated.nemf)
if(NOT last_err MATCHES "truncated")
  message(FATAL_ERROR "truncated blob not reported as truncated")
endif()

# A decoder-only blob (nemf_tools.strip) of the shipped model: smaller, no encoders, the same decode bits;
# the commands that need the encoders refuse it with a message.
set(shipped ${SOURCE}/models/default.nemf)
run(TRUE ${PYTHON} -m nemf_tools.strip ${shipped} -o ${WORK}/stripped.nemf)
file(SIZE ${shipped} full_size)
file(SIZE ${WORK}/stripped.nemf stripped_size)
if(NOT stripped_size LESS full_size)
  message(FATAL_ERROR "the decoder-only blob (${stripped_size} bytes) is not smaller than the model (${full_size})")
endif()
run(TRUE ${NEMF} info ${WORK}/stripped.nemf)
if(NOT last_out MATCHES "local encoder  none\n" OR NOT last_out MATCHES "global encoder none\n")
  message(FATAL_ERROR "the decoder-only blob still has an encoder")
endif()
execute_process(COMMAND ${PYTHON} -c [=[
import json, math, sys
from nemf_tools import blob
arch = blob.read_blob(open(sys.argv[1], "rb").read())["arch"]
z = {"z_l": [math.sin(0.7 * k + 0.3) for k in range(arch["z_l_size"])],
     "z_g": [math.cos(1.3 * k) for k in range(arch["z_g_size"])]}
json.dump(z, open(sys.argv[2], "w"))
]=] ${shipped} ${WORK}/z_shipped.json RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "could not write the shipped model's latents")
endif()
run(TRUE ${NEMF} decode ${shipped} --z ${WORK}/z_shipped.json --frames 9 -o ${WORK}/full.json)
run(TRUE ${NEMF} decode ${WORK}/stripped.nemf --z ${WORK}/z_shipped.json --frames 9 -o ${WORK}/stripped.json)
execute_process(COMMAND ${PYTHON} -c [=[
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
a.pop("model"), b.pop("model")  # the file names differ; every decoded number must be the same
sys.exit(0 if a == b and a["global"] else 1)
]=] ${WORK}/full.json ${WORK}/stripped.json RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "the decoder-only blob decodes differently from the model")
endif()
if(EXISTS ${SOURCE}/../shared/data/mocap/cmu_mb/05_01.bvh)
  run(FALSE ${NEMF} reconstruct ${WORK}/stripped.nemf ${SOURCE}/../shared/data/mocap/cmu_mb/05_01.bvh -o ${WORK}/x.bvh)
  if(EXISTS ${WORK}/x.bvh)
    message(FATAL_ERROR "reconstruct wrote a file from a model without encoders")
  endif()
endif()

# A model from the training tool (smoke mode, real CMU clips) is a valid blob with both encoders.
if(EXISTS ${SOURCE}/../shared/data/mocap/cmu_mb)
  run(TRUE ${PYTHON} -m nemf_tools.train --smoke --out ${WORK}/train)
  run(TRUE ${NEMF} info ${WORK}/train/model.nemf)
  if(NOT last_out MATCHES "local encoder  128 frames x 315 features -> 8" OR NOT last_out MATCHES "global encoder 128 frames x 9 features -> 4")
    message(FATAL_ERROR "trained model lacks its encoders")
  endif()
  run(TRUE ${NEMF} decode ${WORK}/train/model.nemf --frames 4 -o ${WORK}/train/decoded.json)
endif()

# reconstruct / sample / interpolate with the shipped model on a validation clip (needs the CMU clips).
set(default_model ${SOURCE}/models/default.nemf)
set(cmu ${SOURCE}/../shared/data/mocap/cmu_mb)
if(EXISTS ${default_model} AND EXISTS ${cmu}/05_01.bvh AND EXISTS ${cmu}/01_01.bvh)
  run(TRUE ${NEMF} reconstruct ${default_model} ${cmu}/05_01.bvh -o ${WORK}/recon60.bvh --fps 60 --report ${WORK}/recon60.json)
  if(NOT last_out MATCHES "299 frames at 60 fps" OR NOT last_out MATCHES "MPE")
    message(FATAL_ERROR "reconstruct did not report 299 frames at 60 fps and its errors")
  endif()
  run(TRUE ${NEMF} reconstruct ${default_model} ${cmu}/05_01.bvh -o ${WORK}/recon30.bvh)
  run(TRUE ${NEMF} reconstruct ${default_model} ${cmu}/05_01.bvh -o ${WORK}/recon_mirror.bvh --mirror-average
      --report ${WORK}/recon_mirror.json)
  run(TRUE ${NEMF} reconstruct ${default_model} ${cmu}/02_01.bvh -o ${WORK}/short.bvh --fps 24)
  if(NOT last_out MATCHES "padded")
    message(FATAL_ERROR "a clip shorter than one window is not reported as padded")
  endif()
  run(TRUE ${NEMF} sample ${default_model} -o ${WORK}/sample.bvh --seed 7 --fps 60 --seconds 2)
  run(TRUE ${NEMF} sample ${default_model} -o ${WORK}/sample_b.bvh --seed 7 --fps 60 --seconds 2)
  run(TRUE ${NEMF} sample ${default_model} -o ${WORK}/sample_c.bvh --seed 8 --fps 60 --seconds 2)
  run(TRUE ${NEMF} interpolate ${default_model} ${cmu}/05_01.bvh ${cmu}/01_01.bvh -o ${WORK}/interp.bvh --steps 3)
  execute_process(COMMAND ${PYTHON} -c [=[
import json, sys
w = sys.argv[1]
def load(p):
    lines = open(p).read().split("\n")
    names = [l.split()[1] for l in lines if l.strip().startswith(("ROOT", "JOINT"))]
    chans = [l.split()[2:] for l in lines if l.strip().startswith("CHANNELS")]
    i = next(k for k, l in enumerate(lines) if l.startswith("Frames:"))
    n = int(lines[i].split()[1])
    ft = float(lines[i + 1].split(":")[1])
    rows = [l.split() for l in lines[i + 2:] if l.strip()]
    assert len(rows) == n and all(len(r) == sum(len(c) for c in chans) for r in rows), p
    return names, chans, n, ft, rows
src = load(sys.argv[2])
for name, fps, frames in (("recon60.bvh", 60, 299), ("recon30.bvh", 30, 150)):
    names, chans, n, ft, rows = load(w + "/" + name)
    assert names == src[0] and chans == src[1], name
    assert n == frames and abs(ft - 1 / fps) < 1e-9, (name, n, ft)
r = json.load(open(w + "/recon60.json"))
for k in ("mpe_cm", "mre_deg", "moe_deg", "mte_cm", "fde_cm"):
    assert r["errors"][k] > 0, k
assert 0 < r["errors"]["mpe_cm"] < 15 and r["errors"]["frames"] == 150, r["errors"]
pj = r["errors"]["per_joint"]
assert len(pj) == 21 and "Hips" in pj and "RightHand" in pj and pj["Hips"]["mre_deg"] == 0, pj.keys()
assert abs(sum(v["mpe_cm"] for v in pj.values()) / 21 - r["errors"]["mpe_cm"]) < 1e-6
assert r["decode"]["per_frame_ms"]["median"] > 0 and r["decode"]["total_ms"] > 0
assert "reconstruction_cm" in r["foot_skating"] and "definition" in r["foot_skating"]
assert r["mirror_average"] is False
m = json.load(open(w + "/recon_mirror.json"))
assert m["mirror_average"] is True
assert 0 < m["errors"]["mpe_cm"] < 15 and m["errors"]["mpe_cm"] != r["errors"]["mpe_cm"], (m["errors"], r["errors"])
assert load(w + "/recon_mirror.bvh")[2] == 150
a, b, c = (load(w + "/" + s) for s in ("sample.bvh", "sample_b.bvh", "sample_c.bvh"))
assert len(a[0]) == 21 and a[2] == 120 and a[4] == b[4] and a[4] != c[4]
i = load(w + "/interp.bvh")
assert len(i[0]) == 21 and i[2] == 3 * 128, i[2]
print("reconstruct / sample / interpolate outputs ok")
]=] ${WORK} ${cmu}/05_01.bvh RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "reconstruct / sample / interpolate output is wrong")
  endif()

  # Bad arguments and malformed input: a message and a non-zero exit.
  run(FALSE ${NEMF} reconstruct ${default_model} ${cmu}/05_01.bvh)
  run(FALSE ${NEMF} reconstruct ${default_model} -o ${WORK}/x.bvh)
  run(FALSE ${NEMF} reconstruct ${default_model} ${cmu}/05_01.bvh -o ${WORK}/x.bvh --fps 0)
  run(FALSE ${NEMF} reconstruct ${default_model} ${cmu}/05_01.bvh -o ${WORK}/x.bvh --fps abc)
  run(FALSE ${NEMF} reconstruct ${default_model} ${cmu}/05_01.bvh -o ${WORK}/x.bvh --stride 100)
  run(FALSE ${NEMF} reconstruct ${default_model} ${WORK}/missing.bvh -o ${WORK}/x.bvh)
  run(FALSE ${NEMF} reconstruct ${small} ${cmu}/05_01.bvh -o ${WORK}/x.bvh)
  run(FALSE ${NEMF} reconstruct ${default_model} ${cmu}/05_01.bvh -o ${WORK}/no/such/dir/x.bvh)
  file(WRITE ${WORK}/broken.bvh "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Xposition Yposition Zposition\n}\nMOTION\nFrames: 2\nFrame Time: 0.0083333\n1 2 3\n4 5\n")
  run(FALSE ${NEMF} reconstruct ${default_model} ${WORK}/broken.bvh -o ${WORK}/x.bvh)
  if(NOT last_err MATCHES "line 11")
    message(FATAL_ERROR "malformed BVH not reported with its line")
  endif()
  file(WRITE ${WORK}/other.bvh "HIERARCHY\nROOT Pelvis\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n  End Site\n  {\n    OFFSET 0 1 0\n  }\n}\nMOTION\nFrames: 2\nFrame Time: 0.0083333\n0 0 0 0 0 0\n0 0 0 0 0 0\n")
  run(FALSE ${NEMF} reconstruct ${default_model} ${WORK}/other.bvh -o ${WORK}/x.bvh)
  run(FALSE ${NEMF} sample ${default_model} -o ${WORK}/x.bvh --seconds 0.001)
  run(FALSE ${NEMF} sample ${default_model})
  run(FALSE ${NEMF} interpolate ${default_model} ${cmu}/05_01.bvh -o ${WORK}/x.bvh)
  run(FALSE ${NEMF} interpolate ${default_model} ${cmu}/05_01.bvh ${WORK}/broken.bvh -o ${WORK}/x.bvh)
  run(FALSE ${NEMF} interpolate ${default_model} ${cmu}/05_01.bvh ${cmu}/01_01.bvh -o ${WORK}/x.bvh --steps 0)
endif()
