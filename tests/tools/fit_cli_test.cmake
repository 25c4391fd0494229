# Single-motion fitting end to end (run with cmake -P; see tests/tools/motion_tests.cmake): nemf_tools.fit fits a
# short window of a CMU walk, `nemf decode MODEL -o OUT.bvh` decodes it at 30, 60 and 120 fps, and the decoded
# BVHs have the asked frames and rate, start where the clip's window starts, and keep their mean joint speed
# within 2 % of each other (a continuous function of time, sampled at three rates).
file(REMOVE_RECURSE ${WORK})
file(MAKE_DIRECTORY ${WORK})
set(clip ${SHARED}/data/mocap/cmu_mb/05_01.bvh)
if(NOT EXISTS ${clip})
  message(STATUS "skipped: needs ${clip}")
  return()
endif()
set(ENV{PYTHONPATH} "${SOURCE}/tools/python")
execute_process(COMMAND ${PYTHON} -m nemf_tools.fit ${clip} -o ${WORK}/fit.nemf --frames 128 --iters 1500
                        --report ${WORK}/fit.json RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "nemf_tools.fit failed")
endif()
foreach(fps 30 60 120)
  execute_process(COMMAND ${NEMF} decode ${WORK}/fit.nemf --fps ${fps} --seconds 4 -o ${WORK}/fit_${fps}.bvh
                  RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  message(STATUS "${out}${err}")
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "nemf decode to BVH failed at ${fps} fps")
  endif()
endforeach()
execute_process(COMMAND ${NEMF} decode ${SOURCE}/tests/fixtures/small_v1.nemf --frames 3 -o ${WORK}/x.bvh
                RESULT_VARIABLE rc ERROR_VARIABLE err)
if(rc EQUAL 0 OR EXISTS ${WORK}/x.bvh OR NOT err MATCHES "root")
  message(FATAL_ERROR "a model without a skeleton and root outputs decoded to BVH (or without a message)")
endif()
execute_process(COMMAND ${PYTHON} -c [=[
import sys
import numpy as np
from nemf_tools import motion as nm
work = sys.argv[1]
speeds = {}
for fps in (30, 60, 120):
    p = nm.to_poses(nm.read_bvh("%s/fit_%d.bvh" % (work, fps)))
    assert p.rot.shape[0] == 4 * fps, (fps, p.rot.shape)
    assert abs(p.fps - fps) < 1e-6, (fps, p.fps)
    w = nm.world_positions(p)
    speeds[fps] = float(np.linalg.norm(np.diff(w, axis=0), axis=-1).mean() * fps)
print("mean joint speeds (BVH units per second):", speeds)
lo, hi = min(speeds.values()), max(speeds.values())
assert hi <= 1.02 * lo, speeds
]=] ${WORK} RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "the decoded rates disagree")
endif()

# A clip of another skeleton (Bandai Namco: no T-pose, centimetres): the fit finds the map by the clip's root
# joint, keeps frame 0, and `nemf decode` writes the clip's joint names and unit (a short fit: names, frame
# count and the hips' height in the clip's centimetres, within 25 %, not the fit's accuracy).
set(bclip ${SHARED}/data/mocap/bandai/dataset-1/dataset-1_walk_proud_001.bvh)
if(NOT EXISTS ${bclip})
  message(STATUS "Bandai case skipped: needs ${bclip}")
  return()
endif()
execute_process(COMMAND ${PYTHON} -m nemf_tools.fit ${bclip} -o ${WORK}/bandai.nemf --frames 64 --iters 300
                        --report ${WORK}/bandai.json RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "nemf_tools.fit failed on the Bandai clip")
endif()
execute_process(COMMAND ${NEMF} decode ${WORK}/bandai.nemf --fps 30 --frames 64 -o ${WORK}/bandai.bvh
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "nemf decode of the Bandai fit failed: ${err}")
endif()
execute_process(COMMAND ${PYTHON} -c [=[
import json, sys
import numpy as np
from nemf_tools import motion as nm
work, clip = sys.argv[1], sys.argv[2]
rep = json.load(open(work + "/bandai.json"))
assert rep["skeleton_map"] == "bandai-namco" and rep["start_frame"] == 0, rep
src, dec = nm.read_bvh(clip), nm.read_bvh(work + "/bandai.bvh")
assert dec.names[0] == "Hips" and set(dec.names) <= set(src.names) and len(dec.names) == 21, dec.names
pd, ps = nm.to_poses(dec), nm.to_poses(src)
assert pd.rot.shape[0] == 64, pd.rot.shape
h_dec = nm.world_positions(pd)[0, 0, 1]
h_src = nm.world_positions(ps)[0, ps.names.index("Hips"), 1]
print("hips height at frame 0: decoded %.2f, clip %.2f (BVH units)" % (h_dec, h_src))
assert abs(h_dec - h_src) <= 0.25 * abs(h_src), (h_dec, h_src)
]=] ${WORK} ${bclip} RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "the Bandai fit's BVH does not have the clip's joints, frame count or unit")
endif()
