# End-to-end test of the nemf command-line tool (run with cmake -P; see tests/CMakeLists.txt).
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
  set(last_out "${out}" PARENT_SCOPE)
  set(last_err "${err}" PARENT_SCOPE)
endfunction()

set(small ${SOURCE}/tests/fixtures/small_v1.nemf)

# info on the paper-size model: the parameter count of reference §2.1.
run(TRUE ${NEMF} info ${GOLDEN}/paper.nemf)
if(NOT last_out MATCHES "parameters +23,151,766\n")
  message(FATAL_ERROR "paper model does not report 23,151,766 parameters")
endif()
if(NOT last_out MATCHES "verified ok")
  message(FATAL_ERROR "info does not report the checksum")
endif()
run(TRUE ${NEMF} info ${small})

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

# A model from the training tool (smoke mode, real CMU clips) is a valid blob with both encoders.
if(EXISTS ${SOURCE}/../shared/data/mocap/cmu_mb)
  run(TRUE ${PYTHON} ${SOURCE}/tools/nemf_train.py --smoke --out ${WORK}/train)
  run(TRUE ${NEMF} info ${WORK}/train/model.nemf)
  if(NOT last_out MATCHES "local encoder  128 frames x 315 features -> 8" OR NOT last_out MATCHES "global encoder 128 frames x 6 features -> 4")
    message(FATAL_ERROR "trained model lacks its encoders")
  endif()
  run(TRUE ${NEMF} decode ${WORK}/train/model.nemf --frames 4 -o ${WORK}/train/decoded.json)
endif()
