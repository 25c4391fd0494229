# A shipped in-betweening model (run with cmake -P; see tests/lib/inbetween_tests.cmake): DIRECT (default
# models/default_direct.nemf) is PLAIN (models/default.nemf) plus the in-betweening encoders LENM / GENM
# (every section and tensor of PLAIN byte for byte the same), and `nemf inbetween --method direct` with its
# defaults (the mirror average where the map has a mirror plane, MIRROR; feet locked) in-betweens the held-out
# clip CLIP (CMU's 05_01) with every observed frame exact and no iteration run; the warm-started nemf solve
# starts from the direct z.
file(REMOVE_RECURSE ${WORK})
file(MAKE_DIRECTORY ${WORK})
include(${CMAKE_CURRENT_LIST_DIR}/cli_run.cmake)

set(plain ${SOURCE}/models/default.nemf)
set(direct ${SOURCE}/models/default_direct.nemf)
set(clip ${SHARED}/data/mocap/cmu_mb/05_01.bvh)  # a validation clip of the CMU model (never trained on)
set(mirror True)  # the CMU map has a mirror plane
if(DEFINED PLAIN)
  set(plain ${PLAIN})
  set(direct ${DIRECT})
  set(clip ${CLIP})
  set(mirror ${MIRROR})
endif()
foreach(f ${plain} ${direct} ${clip})
  if(NOT EXISTS ${f})
    message(FATAL_ERROR "needs ${f}")
  endif()
endforeach()

execute_process(COMMAND ${PYTHON} -c [=[
import sys
from nemf_tools import blob as nb
plain, direct = (nb.read_blob(open(p, "rb").read()) for p in sys.argv[1:3])
extra = set(direct["tensors"]) - set(plain["tensors"])
assert extra and all(t.startswith(("lenm.", "genm.")) for t in extra), sorted(extra)[:5]
for t, v in plain["tensors"].items():
    assert (direct["tensors"][t] == v).all() and direct["tensors"][t].dtype == v.dtype, t
for k in ("LENC", "GENC"):
    assert direct["encoders"][k] == plain["encoders"][k], k
assert set(direct["encoders"]) == {"LENC", "GENC", "LENM", "GENM"}, sorted(direct["encoders"])
for k in ("arch", "skeleton", "skeleton_map", "prior"):
    assert repr(direct[k]) == repr(plain[k]), k
print("%s = %s + %d LENM / GENM tensors" % (sys.argv[2], sys.argv[1], len(extra)))
]=] ${plain} ${direct} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
message(STATUS "${out}${err}")
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "${direct} is not ${plain} plus LENM / GENM")
endif()

run(TRUE ${NEMF} info ${direct})
if(NOT last_out MATCHES "in-betweening local encoder \\(LENM\\) +128 frames x [0-9]+ features")
  message(FATAL_ERROR "nemf info does not report LENM")
endif()
foreach(mask "--gap;30" "--every;20")
  string(REGEX REPLACE "[-;]" "" tag "${mask}")
  run(TRUE ${NEMF} inbetween ${direct} ${clip} -o ${WORK}/${tag}.bvh ${mask} --method direct --report ${WORK}/${tag}.json)
endforeach()
run(TRUE ${NEMF} inbetween ${direct} ${clip} -o ${WORK}/warm.bvh --gap 30 --iters 2 --no-mirror-average --time-shifts 1
    --report ${WORK}/warm.json)

execute_process(COMMAND ${PYTHON} -c [=[
import json, sys
work, mirror = sys.argv[1], sys.argv[2] == "True"
for tag in ("gap30", "every20"):
    r = json.load(open(work + "/" + tag + ".json"))
    assert r["method"] == "direct" and r["mirror_average"] is mirror and r["lock_feet"] is True, r
    assert r["solve"]["energy_per_iteration"] == [] and r["solve"]["direct_latents_ms"] > 0, r["solve"]
    e = r["errors"]
    assert e["observed_max_rotation_deg"] <= 0.01 and e["observed_max_position_mm"] <= 0.01, e
    print("%s: L2P %.4f, %.2f ms" % (tag, e["l2p"], r["solve"]["total_ms"]))
w = json.load(open(work + "/warm.json"))
assert w["solve"]["warm_start"] is True and len(w["solve"]["energy_per_iteration"]) == 2, w["solve"]
]=] ${WORK} ${mirror} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
message(STATUS "${out}${err}")
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "report checks failed")
endif()
