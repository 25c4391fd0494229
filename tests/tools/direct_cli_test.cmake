# `nemf inbetween --method direct` and the warm-started `--method nemf` end to end (run with cmake -P; see
# tests/lib/inbetween_tests.cmake). DIRECT is a blob with the in-betweening encoders LENM / GENM made at test
# time (nemf_tools.direct, a few steps from models/default.nemf); the shipped model has none.
# Checks: without the sections --method direct fails with a message and writes no file; one observed frame is
# refused; with them it in-betweens (observed frames exact, the report's solve.total_ms covers the whole
# method and no iteration is run; the mirror average is on by default, one view in time); --no-warm-start is
# refused for it; the nemf solver starts from the direct z unless --no-warm-start, and with --iters 0 it gives
# exactly the direct method's output.
file(REMOVE_RECURSE ${WORK})
file(MAKE_DIRECTORY ${WORK})
include(${CMAKE_CURRENT_LIST_DIR}/cli_run.cmake)

set(plain ${SOURCE}/models/default.nemf)
set(clip ${SHARED}/data/mocap/cmu_mb/05_01.bvh)
if(NOT EXISTS ${clip})
  message(FATAL_ERROR "needs ${clip}")
endif()
if(NOT EXISTS ${DIRECT})
  message(FATAL_ERROR "needs the LENM / GENM blob ${DIRECT} (test direct_generate_model)")
endif()

run(FALSE ${NEMF} inbetween ${plain} ${clip} -o ${WORK}/none.bvh --gap 30 --method direct)
if(NOT last_err MATCHES "no in-betweening encoders" OR EXISTS ${WORK}/none.bvh)
  message(FATAL_ERROR "--method direct without LENM / GENM: no clear error, or an output file")
endif()
run(FALSE ${NEMF} inbetween ${DIRECT} ${clip} -o ${WORK}/one.bvh --gap 127 --method direct)  # frame 127 alone observed
if(NOT last_err MATCHES "only one frame" OR EXISTS ${WORK}/one.bvh)
  message(FATAL_ERROR "one observed frame: no clear error, or an output file")
endif()
run(FALSE ${NEMF} inbetween ${DIRECT} ${clip} -o ${WORK}/x.bvh --gap 30 --method direct --no-warm-start)
if(NOT last_err MATCHES "applies to --method nemf only" OR EXISTS ${WORK}/x.bvh)
  message(FATAL_ERROR "--method direct --no-warm-start: no clear error, or an output file")
endif()

run(TRUE ${NEMF} info ${DIRECT})
if(NOT last_out MATCHES "in-betweening local encoder \\(LENM\\) +128 frames x 316 features")
  message(FATAL_ERROR "nemf info does not report LENM")
endif()
run(TRUE ${NEMF} info ${plain})
if(last_out MATCHES "LENM")
  message(FATAL_ERROR "nemf info reports LENM for a blob without it")
endif()

run(TRUE ${NEMF} inbetween ${DIRECT} ${clip} -o ${WORK}/direct.bvh --gap 30 --method direct --report ${WORK}/direct.json)
if(NOT last_out MATCHES "with direct into")
  message(FATAL_ERROR "the direct run does not say its method")
endif()
run(TRUE ${NEMF} inbetween ${DIRECT} ${clip} -o ${WORK}/direct_free.bvh --every 20 --method direct --no-lock-feet
    --report ${WORK}/direct_free.json)
run(TRUE ${NEMF} inbetween ${DIRECT} ${clip} -o ${WORK}/direct_gap_free.bvh --gap 30 --method direct --no-lock-feet
    --no-mirror-average)
run(TRUE ${NEMF} inbetween ${DIRECT} ${clip} -o ${WORK}/warm.bvh --gap 30 --iters 3 --no-mirror-average --time-shifts 1
    --report ${WORK}/warm.json)
run(TRUE ${NEMF} inbetween ${DIRECT} ${clip} -o ${WORK}/cold.bvh --gap 30 --iters 3 --no-mirror-average --time-shifts 1
    --no-warm-start --report ${WORK}/cold.json)
run(TRUE ${NEMF} inbetween ${plain} ${clip} -o ${WORK}/plain.bvh --gap 30 --iters 3 --no-mirror-average --time-shifts 1
    --report ${WORK}/plain.json)
run(TRUE ${NEMF} inbetween ${DIRECT} ${clip} -o ${WORK}/warm0.bvh --gap 30 --iters 0 --no-mirror-average --time-shifts 1
    --no-lock-feet)

execute_process(COMMAND ${PYTHON} -c [=[
import json, sys
work = sys.argv[1]
load = lambda n: json.load(open(work + "/" + n + ".json"))
d, f, w, c, p = load("direct"), load("direct_free"), load("warm"), load("cold"), load("plain")
for r, lock in ((d, True), (f, False)):
    assert r["method"] == "direct" and r["lock_feet"] is lock, (r["method"], r["lock_feet"])
    s = r["solve"]
    assert s["energy_per_iteration"] == [], "direct runs no iteration"
    assert 0 < s["direct_latents_ms"] <= s["total_ms"], s
    e = r["errors"]
    assert e["observed_max_rotation_deg"] < 1e-3 and e["observed_max_position_mm"] < 0.1, e
    assert e["l2p"] > 0 and e["hidden_frames"] == r["mask"]["hidden_count"], e
assert d["mask"]["hidden_count"] == 30 and f["mask"]["kind"] == "every"
# direct's defaults: the mirror average (the CMU map has a mirror plane), one view in time
assert d["mirror_average"] is True and d["time_shift_views"] == 1, (d["mirror_average"], d["time_shift_views"])
assert w["solve"]["warm_start"] is True and c["solve"]["warm_start"] is False and p["solve"]["warm_start"] is False
assert w["solve"]["direct_latents_ms"] > 0 and "direct_latents_ms" not in c["solve"]
# the cold start on the LENM / GENM blob is the shipped model's start (same LENC / GENC, decoder)
assert c["solve"]["initial_energy"] == p["solve"]["initial_energy"], (c["solve"], p["solve"])
assert w["solve"]["initial_energy"] != c["solve"]["initial_energy"], (w["solve"], c["solve"])
assert len(w["solve"]["energy_per_iteration"]) == 3
print("direct L2P %.4f (%.2f ms), warm initial energy %.6g, cold %.6g" % (
    d["errors"]["l2p"], d["solve"]["total_ms"], w["solve"]["initial_energy"], c["solve"]["initial_energy"]))
]=] ${WORK} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
message(STATUS "${out}${err}")
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "report checks failed")
endif()

# --iters 0 warm-started = the direct z decoded and constrained: the same file as --method direct.
file(SHA256 ${WORK}/warm0.bvh h0)
file(SHA256 ${WORK}/direct_gap_free.bvh h1)
if(NOT h0 STREQUAL h1)
  message(FATAL_ERROR "nemf --iters 0 warm-started differs from --method direct")
endif()
file(STRINGS ${WORK}/direct.bvh frames_line REGEX "^Frames:")
if(NOT frames_line MATCHES "Frames:[ \t]*128")
  message(FATAL_ERROR "direct.bvh does not have 128 frames: ${frames_line}")
endif()
