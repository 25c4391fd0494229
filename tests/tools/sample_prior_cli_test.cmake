# nemf sample with a PRIO prior (weights_format.md §12), end to end (run with cmake -P; see tests/CMakeLists.txt):
# the shipped model with a prior written here (no training data needed) samples otherwise than with
# --prior standard, the same for the same --seed, differently for another seed; --prior standard equals the
# plain model's N(0, I) draw; a prior of zero spread (scale 0, rank 0) gives its mean for every seed.
file(REMOVE_RECURSE ${WORK})
file(MAKE_DIRECTORY ${WORK})
include(${CMAKE_CURRENT_LIST_DIR}/cli_run.cmake)
set(default_model ${SOURCE}/models/default.nemf)

execute_process(COMMAND ${PYTHON} -c [=[
import sys
import numpy as np
from nemf_tools import blob as nb
src, work = sys.argv[1], sys.argv[2]
info = nb.read_blob(open(src, "rb").read())
d = info["arch"]["z_l_size"] + info["arch"]["z_g_size"]
i = np.arange(d)
tensors = [(e["name"], info["stored"][e["name"]]) for e in info["tensor_entries"]]
prior = {"mean": 0.2 * np.sin(i), "scale": np.full(d, 0.3), "factor": 0.2 * np.stack([np.cos(i), np.sin(2 * i), np.cos(3 * i)])}
open(work + "/prior.nemf", "wb").write(nb.rewrite_blob(info, tensors, prior=prior))
point = {"mean": 0.2 * np.sin(i), "scale": np.zeros(d), "factor": np.zeros((0, d))}
open(work + "/point.nemf", "wb").write(nb.rewrite_blob(info, tensors, prior=point))
assert nb.read_blob(open(work + "/prior.nemf", "rb").read())["prior"]["factor"].shape == (3, d)
]=] ${default_model} ${WORK} RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "could not write the PRIO blobs")
endif()

run(TRUE ${NEMF} info ${WORK}/prior.nemf)
if(NOT last_out MATCHES "PRIO prior \\(Gaussian, rank 3")
  message(FATAL_ERROR "nemf info does not report the PRIO prior")
endif()
run(TRUE ${NEMF} sample ${WORK}/prior.nemf -o ${WORK}/a.bvh --seed 5)
if(NOT last_out MATCHES "PRIO prior")
  message(FATAL_ERROR "nemf sample does not say it drew from the PRIO prior")
endif()
run(TRUE ${NEMF} sample ${WORK}/prior.nemf -o ${WORK}/b.bvh --seed 5)
run(TRUE ${NEMF} sample ${WORK}/prior.nemf -o ${WORK}/c.bvh --seed 5 --prior standard)
if(NOT last_out MATCHES "N\\(0, I\\)")
  message(FATAL_ERROR "nemf sample --prior standard does not say N(0, I)")
endif()
run(TRUE ${NEMF} sample ${default_model} -o ${WORK}/d.bvh --seed 5 --prior standard)
run(TRUE ${NEMF} sample ${WORK}/prior.nemf -o ${WORK}/e.bvh --seed 6)
run(TRUE ${NEMF} sample ${WORK}/point.nemf -o ${WORK}/p1.bvh --seed 1)
run(TRUE ${NEMF} sample ${WORK}/point.nemf -o ${WORK}/p2.bvh --seed 2)
run(FALSE ${NEMF} sample ${WORK}/prior.nemf -o ${WORK}/x.bvh --prior fitted)

function(same a b expect)
  file(READ ${WORK}/${a} ta)
  file(READ ${WORK}/${b} tb)
  if(expect AND NOT ta STREQUAL tb)
    message(FATAL_ERROR "${a} and ${b} should be the same")
  elseif(NOT expect AND ta STREQUAL tb)
    message(FATAL_ERROR "${a} and ${b} should differ")
  endif()
endfunction()
same(a.bvh b.bvh TRUE)    # deterministic per seed
same(a.bvh c.bvh FALSE)   # the prior is used
same(c.bvh d.bvh TRUE)    # --prior standard is N(0, I) whatever prior the blob carries
same(a.bvh e.bvh FALSE)   # the seed matters
same(p1.bvh p2.bvh TRUE)  # zero spread: z = mean whatever the seed
same(p1.bvh a.bvh FALSE)
message(STATUS "nemf sample with a PRIO prior ok")
