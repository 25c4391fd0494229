# Skeleton maps, --first-frame, nemf encode / decode --z, end to end (cmake -P; tests/tools/motion_tests.cmake):
# * a CMU clip written without its T-pose frame: --first-frame auto keeps frame 0, and an in-between of it
#   honours every observed frame of the INPUT file within 0.01 mm and 0.01 deg (the old unconditional drop
#   moved them by up to 277 mm);
# * nemf encode of a one-window clip, then nemf decode --z: the same joint positions as nemf reconstruct;
# * a user's skeleton map with other joint names reads a renamed clip as the model's map reads the original;
# * bad maps, a missing joint, a bad --first-frame: a message and a non-zero exit, no output.
file(REMOVE_RECURSE ${WORK})
file(MAKE_DIRECTORY ${WORK})
include(${CMAKE_CURRENT_LIST_DIR}/cli_run.cmake)

set(model ${SOURCE}/models/default.nemf)
set(clip ${SHARED}/data/mocap/cmu_mb/05_01.bvh)
if(NOT EXISTS ${model} OR NOT EXISTS ${clip})
  message(STATUS "skipped: needs models/default.nemf and ${clip}")
  return()
endif()
set(ENV{PYTHONPATH} "${SOURCE}/tools/python")

# Fixtures from 05_01 (nemf_tools.motion writes them): without its T-pose; one 128-frame window at 30 fps
# (T-pose + 509 frames at 120 fps); renamed joints with a map saying so.
execute_process(COMMAND ${PYTHON} -c [=[
import json, sys
import numpy as np
from nemf_tools import motion as nm
src, work, cmu_map = sys.argv[1], sys.argv[2], sys.argv[3]
c = nm.read_bvh(src)
assert nm.first_frame_is_rest(c)
c0 = nm.read_bvh(src)
c0.motion = c0.motion[1:]
assert not nm.first_frame_is_rest(c0)
open(work + "/no_tpose.bvh", "w").write(nm.write_bvh(c0))
c1 = nm.read_bvh(src)
c1.motion = c1.motion[:510]
open(work + "/one_window.bvh", "w").write(nm.write_bvh(c1))
c2 = nm.read_bvh(src)
c2.names = ["user_" + n for n in c2.names]
open(work + "/renamed.bvh", "w").write(nm.write_bvh(c2))
m = json.load(open(cmu_map))
m["name"] = "user"
m["joints"] = [[a, "user_" + b] for a, b in m["joints"]]
json.dump(m, open(work + "/user_map.json", "w"))
bad = dict(m)
bad["joints"] = [[a, "user_NoSuchFoot" if a == "LeftFoot" else b] for a, b in m["joints"]]
json.dump(bad, open(work + "/missing_joint_map.json", "w"))
other = dict(m)
other["joints"] = [[a + "_x", b] for a, b in m["joints"]]
json.dump(other, open(work + "/other_model_map.json", "w"))
open(work + "/not_json_map.json", "w").write("{\"joints\": [")
twice = dict(m)
twice["joints"] = [[a, "user_Hips" if a == "Spine" else b] for a, b in m["joints"]]
json.dump(twice, open(work + "/twice_map.json", "w"))
c3 = nm.read_bvh(src)  # a position channel on LeftLeg that changes over time
c3.channels[c3.names.index("LeftLeg")] = [0, 1, 2] + c3.channels[c3.names.index("LeftLeg")]
col = sum(len(ch) for ch in c3.channels[:c3.names.index("LeftLeg")])
off = c3.offsets[c3.names.index("LeftLeg")]
extra = np.tile(np.asarray(off, dtype=float), (c3.motion.shape[0], 1))
extra[:, 0] += np.linspace(0.0, 1.0, c3.motion.shape[0])
c3.motion = np.concatenate([c3.motion[:, :col], extra, c3.motion[:, col:]], axis=1)
open(work + "/moving_joint.bvh", "w").write(nm.write_bvh(c3))
c4 = nm.read_bvh(src)
c4.motion = c4.motion[:200]  # T-pose + 199 frames at 120 fps: 50 frames at 30 fps
open(work + "/short.bvh", "w").write(nm.write_bvh(c4))
]=] ${clip} ${WORK} ${SOURCE}/models/maps/cmu_cgspeed.json RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "could not write the fixtures")
endif()

# World joint positions of two BVH files compared by joint name (the model's joints: the CMU map's source
# joints; the others are written at rest), frame a of the first against frame a * step + offset of the second, in the files' units * unit.
set(compare_py [=[
import sys
import numpy as np
from nemf_tools import motion as nm
a, b = nm.read_bvh(sys.argv[1]), nm.read_bvh(sys.argv[2])
step, offset, unit, frames = int(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5]), sys.argv[6]
pa, pb = nm.world_positions(nm.to_poses(a)), nm.world_positions(nm.to_poses(b))
from nemf_tools import skeleton_map as sm
names = [n for n in sm.load(sys.argv[8] if len(sys.argv) > 8 else "cmu").source if n in a.names and n in b.names]
assert len(names) == 21, names
ia, ib = [a.names.index(n) for n in names], [b.names.index(n) for n in names]
rows = range(pa.shape[0]) if frames == "all" else [int(x) for x in frames.split(",")]
worst = max(float(np.abs(pa[r][ia] - pb[r * step + offset][ib]).max()) for r in rows) * unit
ra, rb = nm.to_poses(a).rot, nm.to_poses(b).rot
deg = max(float(nm._geodesic_deg(ra[r][ia[1:]], rb[r * step + offset][ib[1:]]).max()) for r in rows)
ok = worst <= float(sys.argv[7]) and deg <= 0.01
print("%d joints, %d frames: max %.4g mm, local rotations (joints 1..) max %.3g deg" % (len(names), len(rows), 1000 * worst, deg),
      file=sys.stdout if ok else sys.stderr)
sys.exit(0 if ok else 1)
]=])
set(cmu_unit 0.05644444444444444)
# The same for the local rotations of those joints (degrees) and the root position (mm): files of different
# skeletons (reconstruct writes the input's, decode the model's).
set(compare_rot_py [=[
import sys
import numpy as np
from nemf_tools import motion as nm
from nemf_tools import skeleton_map as sm
a, b = nm.read_bvh(sys.argv[1]), nm.read_bvh(sys.argv[2])
unit = float(sys.argv[3])
pa, pb = nm.to_poses(a), nm.to_poses(b)
names = sm.load("cmu").source
ia, ib = [a.names.index(n) for n in names], [b.names.index(n) for n in names]
assert pa.frames == pb.frames, (pa.frames, pb.frames)
deg = float(nm._geodesic_deg(pa.rot[:, ia], pb.rot[:, ib]).max())
mm = 1000 * unit * float(np.abs(pa.trans[:, ia[0]] - pb.trans[:, ib[0]]).max())
ok = deg <= 0.01 and mm <= 0.01
print("%d joints, %d frames: rotations max %.3g deg, root max %.3g mm" % (len(names), pa.frames, deg, mm),
      file=sys.stdout if ok else sys.stderr)
sys.exit(0 if ok else 1)
]=])

# 1. --first-frame auto on a clip without its T-pose: nothing is dropped, the observed frames are the input's.
run(TRUE ${NEMF} inbetween ${model} ${WORK}/no_tpose.bvh -o ${WORK}/ib.bvh --gap 30 --method slerp)
# Window frames 0..48 and 79..127 are observed (gap 30 in 128: frames 49..78); model frame i = input frame 4i.
set(observed "")
foreach(i RANGE 0 48)
  list(APPEND observed ${i})
endforeach()
foreach(i RANGE 79 127)
  list(APPEND observed ${i})
endforeach()
string(REPLACE ";" "," observed "${observed}")
run(TRUE ${PYTHON} -c "${compare_py}" ${WORK}/ib.bvh ${WORK}/no_tpose.bvh 4 0 ${cmu_unit} ${observed} 1e-5)
# The same clip read with --first-frame rest loses its first frame: the observed frames move.
run(TRUE ${NEMF} inbetween ${model} ${WORK}/no_tpose.bvh -o ${WORK}/ib_rest.bvh --gap 30 --method slerp --first-frame rest)
run(FALSE ${PYTHON} -c "${compare_py}" ${WORK}/ib_rest.bvh ${WORK}/no_tpose.bvh 4 0 ${cmu_unit} ${observed} 1e-5)
# The CMU clip with its T-pose: auto drops it (observed frame i is input frame 4i + 1).
run(TRUE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/ib_cmu.bvh --gap 30 --method slerp)
run(TRUE ${PYTHON} -c "${compare_py}" ${WORK}/ib_cmu.bvh ${clip} 4 1 ${cmu_unit} ${observed} 1e-5)

# 2. encode then decode --z gives reconstruct's positions on a one-window clip.
run(TRUE ${NEMF} reconstruct ${model} ${WORK}/one_window.bvh -o ${WORK}/rec.bvh)
if(NOT last_out MATCHES "1 window")
  message(FATAL_ERROR "the one-window fixture is not one window")
endif()
run(TRUE ${NEMF} encode ${model} ${WORK}/one_window.bvh -o ${WORK}/z.json)
run(TRUE ${NEMF} decode ${model} --z ${WORK}/z.json --frames 128 -o ${WORK}/dec.bvh)
run(TRUE ${PYTHON} -c "${compare_rot_py}" ${WORK}/dec.bvh ${WORK}/rec.bvh ${cmu_unit})
# --start / --frames: one window; with --frames 128 from 0 it is the first of every window's (the features of
# a clip cut to the window differ at its last frame: velocities are backward differences there).
run(TRUE ${NEMF} encode ${model} ${clip} -o ${WORK}/z_all.json)
execute_process(COMMAND ${PYTHON} -c [=[
import json, sys
d = json.load(open(sys.argv[1]))
assert len(d["windows"]) == 2 and d["windows"][0]["start_frame"] == 0 and d["windows"][1]["start_frame"] == 22, d["windows"]
assert d["z_l"] == d["windows"][0]["z_l"] and len(d["z_l"]) == 256 and len(d["z_g"]) == 32
assert d["first_frame_dropped"] is True
]=] ${WORK}/z_all.json RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "nemf encode's windows are not reconstruct's")
endif()
run(TRUE ${NEMF} encode ${model} ${clip} -o ${WORK}/z_w.json --frames 128)
run(TRUE ${NEMF} encode ${model} ${clip} -o ${WORK}/z_w1.json --start 0.7333333333 --frames 100)
execute_process(COMMAND ${PYTHON} -c [=[
import json, sys
a, b, c = (json.load(open(p)) for p in sys.argv[1:4])
w = b["windows"][0]
assert len(a["windows"]) == 1 and a["z_l"] == w["z_l"] and a["z_g"] == w["z_g"], "the same window encodes differently"
assert len(c["windows"]) == 1 and c["windows"][0]["start_frame"] == 22 and c["windows"][0]["frames"] == 100
assert c["z_l"] != w["z_l"] and c["origin"] != w["origin"]
]=] ${WORK}/z_w.json ${WORK}/z_all.json ${WORK}/z_w1.json RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "encode --frames / --start do not pick the window asked for")
endif()

# 3. A user's map for renamed joints reads the renamed clip as the model's map reads the original.
run(TRUE ${NEMF} reconstruct ${model} ${WORK}/renamed.bvh -o ${WORK}/rec_user.bvh --skeleton-map ${WORK}/user_map.json)
run(TRUE ${NEMF} reconstruct ${model} ${clip} -o ${WORK}/rec_own.bvh)
execute_process(COMMAND ${PYTHON} -c [=[
import sys
from nemf_tools import motion as nm
a, b = nm.read_bvh(sys.argv[1]), nm.read_bvh(sys.argv[2])
assert a.names == ["user_" + n for n in b.names]
assert (a.motion == b.motion).all(), "the renamed clip reconstructs differently"
]=] ${WORK}/rec_user.bvh ${WORK}/rec_own.bvh RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "--skeleton-map with renamed joints differs from the model's map")
endif()

# 4. Bad input: a message, a non-zero exit, no output file.
run(FALSE ${NEMF} reconstruct ${model} ${WORK}/renamed.bvh -o ${WORK}/bad1.bvh)
if(NOT last_err MATCHES "joint 'Hips' is not in the clip")
  message(FATAL_ERROR "a clip the map does not fit does not name the joint")
endif()
run(FALSE ${NEMF} reconstruct ${model} ${WORK}/renamed.bvh -o ${WORK}/bad2.bvh --skeleton-map ${WORK}/missing_joint_map.json)
if(NOT last_err MATCHES "user_NoSuchFoot")
  message(FATAL_ERROR "a missing source joint is not named")
endif()
run(FALSE ${NEMF} reconstruct ${model} ${clip} -o ${WORK}/bad3.bvh --skeleton-map ${WORK}/other_model_map.json)
run(FALSE ${NEMF} reconstruct ${model} ${clip} -o ${WORK}/bad4.bvh --skeleton-map ${WORK}/not_json_map.json)
if(NOT last_err MATCHES "not JSON")
  message(FATAL_ERROR "a malformed map is not reported as such")
endif()
run(FALSE ${NEMF} reconstruct ${model} ${clip} -o ${WORK}/bad5.bvh --skeleton-map ${WORK}/no_such_map.json)
run(FALSE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/bad6.bvh --gap 30 --first-frame sometimes)
run(FALSE ${NEMF} encode ${model} ${clip} -o ${WORK}/bad7.json --start 100)
run(FALSE ${NEMF} reconstruct ${model} ${WORK}/renamed.bvh -o ${WORK}/bad8.bvh --skeleton-map ${WORK}/twice_map.json)
if(NOT last_err MATCHES "source joint 'user_Hips' named twice")
  message(FATAL_ERROR "a map naming a joint twice is not reported")
endif()
run(FALSE ${NEMF} reconstruct ${model} ${WORK}/moving_joint.bvh -o ${WORK}/bad9.bvh)
if(NOT last_err MATCHES "joint 'LeftLeg' has position channels that change")
  message(FATAL_ERROR "position channels on a joint the map does not expect to move are not reported")
endif()
run(FALSE ${NEMF} encode ${model} ${WORK}/short.bvh -o ${WORK}/bad10.json)
if(NOT last_err MATCHES "fewer than the encoders' 128-frame window")
  message(FATAL_ERROR "a clip shorter than the window is not reported")
endif()
run(TRUE ${NEMF} encode ${model} ${WORK}/short.bvh -o ${WORK}/short.json --frames 50)
foreach(i 1 2 3 4 5 6 8 9)
  if(EXISTS ${WORK}/bad${i}.bvh)
    message(FATAL_ERROR "a failed run wrote bad${i}.bvh")
  endif()
endforeach()
if(EXISTS ${WORK}/bad7.json OR EXISTS ${WORK}/bad10.json)
  message(FATAL_ERROR "a failed encode wrote its output")
endif()

# The Bandai Namco model (models/bandai.nemf, its own map: other joint names, centimetres, no mirror) on one of
# its validation takes (no T-pose): nemf inbetween with the defaults (time shifts, feet locked) keeps the
# observed frames exact, and nemf renavigate's defaults run; both need the map's feet, not CMU's.
set(bmodel ${SOURCE}/models/bandai.nemf)
set(bclip ${SHARED}/data/mocap/bandai/dataset-1/dataset-1_walk_proud_001.bvh)
if(EXISTS ${bmodel} AND EXISTS ${bclip})
  run(TRUE ${NEMF} inbetween ${bmodel} ${bclip} -o ${WORK}/bandai_ib.bvh --gap 30)
  if(NOT last_out MATCHES "with nemf")
    message(FATAL_ERROR "nemf inbetween's default method is not nemf")
  endif()
  run(TRUE ${PYTHON} -c "${compare_py}" ${WORK}/bandai_ib.bvh ${bclip} 1 0 0.01 ${observed} 1e-5 bandai)
  run(TRUE ${NEMF} renavigate ${bmodel} ${bclip} -o ${WORK}/bandai_rn.bvh --line 4)
  # Foot locking counts its contact heights from the window's floor (Bandai Namco's toes sit about 5 cm above
  # 0): on the rerooted circle it must hold some foot, so the locked file differs from the plain one.
  run(TRUE ${NEMF} renavigate ${bmodel} ${bclip} -o ${WORK}/bandai_rr.bvh --circle 1.5 --method reroot)
  run(TRUE ${NEMF} renavigate ${bmodel} ${bclip} -o ${WORK}/bandai_rrl.bvh --circle 1.5 --method reroot --lock-feet)
  file(READ ${WORK}/bandai_rr.bvh rr)
  file(READ ${WORK}/bandai_rrl.bvh rrl)
  if(rr STREQUAL rrl)
    message(FATAL_ERROR "--lock-feet locked no foot of the Bandai Namco walk")
  endif()
else()
  message(STATUS "Bandai Namco case skipped: needs ${bmodel} and ${bclip}")
endif()
