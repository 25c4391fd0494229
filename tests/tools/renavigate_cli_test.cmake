# `nemf renavigate` end to end (run with cmake -P; see tests/tools/motion_tests.cmake): bad input exits non-zero
# with a message and writes no output file; the reroot baseline puts the root exactly on the path; nemf
# follows a 4 m line within 5 cm with few iterations; the output BVH has the window's frames.
file(REMOVE_RECURSE ${WORK})
file(MAKE_DIRECTORY ${WORK})

function(run expect_success)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  message(STATUS "$ ${ARGN}\n${out}${err}")
  if(expect_success AND NOT rc EQUAL 0)
    message(FATAL_ERROR "failed (exit ${rc})")
  elseif(NOT expect_success AND rc EQUAL 0)
    message(FATAL_ERROR "should have failed")
  endif()
  if(NOT expect_success AND err STREQUAL "")
    message(FATAL_ERROR "failed without a message")
  endif()
  if(NOT expect_success AND EXISTS ${WORK}/x.bvh)
    message(FATAL_ERROR "a failed run wrote its output file")
  endif()
  set(last_out "${out}" PARENT_SCOPE)
  set(last_err "${err}" PARENT_SCOPE)
endfunction()

set(model ${SOURCE}/models/default.nemf)
set(cmu ${SHARED}/data/mocap/cmu_mb)
set(clip ${cmu}/05_01.bvh)
if(NOT EXISTS ${model} OR NOT EXISTS ${clip} OR NOT EXISTS ${cmu}/02_01.bvh)
  message(STATUS "skipped: needs models/default.nemf and ${cmu}/05_01.bvh, 02_01.bvh")
  return()
endif()

# Paths: 128 points (the window), then wrong counts, a point that is not finite, a zero-length path.
set(points "")
foreach(f RANGE 127)
  math(EXPR x "${f} * 3")
  string(APPEND points "[0.0${x}, 0.5],")
endforeach()
string(REGEX REPLACE ",$" "" points "${points}")
file(WRITE ${WORK}/path128.json "{\"points\": [${points}]}")
file(WRITE ${WORK}/path3.json "{\"points\": [[0, 0], [1, 0], [2, 0]]}")
string(REPLACE "[0.06, 0.5]" "[1e999, 0.5]" inf_points "${points}")
file(WRITE ${WORK}/path_inf.json "{\"points\": [${inf_points}]}")
string(REGEX REPLACE "\\[[^]]*\\]" "[1, 2]" still_points "${points}")
file(WRITE ${WORK}/path_still.json "{\"points\": [${still_points}]}")
file(WRITE ${WORK}/path_bad.json "{\"points\": [[0, 0], [1]]}")

run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh)                                   # no path
if(NOT last_err MATCHES "exactly one of --path")
  message(FATAL_ERROR "a missing path is not explained")
endif()
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --line 4 --circle 1)               # two paths
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --path ${WORK}/path3.json)          # 3 points, 128 frames
if(NOT last_err MATCHES "3 points" OR NOT last_err MATCHES "128 frames")
  message(FATAL_ERROR "a path with the wrong number of points is not explained")
endif()
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --path ${WORK}/path128.json --frames 100)
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --path ${WORK}/path_inf.json)
if(NOT last_err MATCHES "not finite|expected")
  message(FATAL_ERROR "a path with an infinite point is not refused as such")
endif()
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --path ${WORK}/path_still.json)
if(NOT last_err MATCHES "zero length")
  message(FATAL_ERROR "a zero-length path is not refused as such")
endif()
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --path ${WORK}/path_bad.json)
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --path ${WORK}/missing.json)
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --line 0)
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --line -2)
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --circle 0)
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --sine 0.5,0)                    # non-positive period
if(NOT last_err MATCHES "positive period")
  message(FATAL_ERROR "--sine with a zero period is not explained")
endif()
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --sine 0.5,-2)
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --sine 0.5)
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --sine nan,2)
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --line 4 --method spline)
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --line 4 --weights 1,2)
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --line 4 --init random)
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --line 4 --lock-feet --no-lock-feet)
run(FALSE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/x.bvh --line 4 --frames 129)             # over the clip length
run(FALSE ${NEMF} renavigate ${model} ${cmu}/02_01.bvh -o ${WORK}/x.bvh --line 4)                 # shorter than the window
if(NOT last_err MATCHES "too short")
  message(FATAL_ERROR "a reference shorter than the window is not reported as too short")
endif()
run(FALSE ${NEMF} renavigate ${SOURCE}/tests/fixtures/small_v1.nemf ${clip} -o ${WORK}/x.bvh --line 4)

# reroot: the root is on the path exactly; nemf: a 4 m line within 5 cm after 40 iterations.
run(TRUE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/reroot.bvh --path ${WORK}/path128.json --method reroot
    --report ${WORK}/reroot.json)
run(TRUE ${NEMF} renavigate ${model} ${clip} -o ${WORK}/nemf.bvh --line 4 --iters 60 --report ${WORK}/nemf.json)
if(NOT last_out MATCHES "60 iterations")
  message(FATAL_ERROR "nemf renavigate did not report its iterations")
endif()
execute_process(COMMAND ${PYTHON} -c [=[
import json, sys
work = sys.argv[1]
def frames(p):
    lines = open(p).read().split("\n")
    i = next(k for k, l in enumerate(lines) if l.startswith("Frames:"))
    n = int(lines[i].split()[1])
    assert abs(float(lines[i + 1].split(":")[1]) - 1 / 30) < 1e-6, "not the model's 30 fps"
    assert len([l for l in lines[i + 2:] if l.strip()]) == n
    return n
for name in ("reroot", "nemf"):
    assert frames(work + "/" + name + ".bvh") == 128, name
r = json.load(open(work + "/reroot.json"))
n = json.load(open(work + "/nemf.json"))
assert r["measures"]["trajectory_error_cm"] < 1e-3, r["measures"]
assert n["measures"]["trajectory_error_cm"] < 5.0, n["measures"]
assert n["solve"]["iterations"] == 60 and len(n["solve"]["energy_per_iteration"]) == 61
assert n["solve"]["best_energy"] < 0.5 * n["solve"]["initial_energy"], n["solve"]
for rep in (r, n):
    m = rep["measures"]
    assert m["foot_skating_reference_cm"] > 0 and m["foot_skating_cm"] > 0 and m["style_distance"] >= -1e-4, m
print("renavigate outputs checked")
]=] ${WORK} RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "renavigate outputs are wrong")
endif()
