# `nemf inbetween` end to end (run with cmake -P; see tests/lib/inbetween_tests.cmake): error paths with a
# message and a non-zero exit, and SLERP / inertialization runs on a CMU clip whose output BVH is checked
# against the input (hierarchy, frame count and rate, observed frames equal to the input's).
file(REMOVE_RECURSE ${WORK})
file(MAKE_DIRECTORY ${WORK})

include(${CMAKE_CURRENT_LIST_DIR}/cli_run.cmake)

set(model ${SOURCE}/models/default.nemf)
set(cmu ${SHARED}/data/mocap/cmu_mb)
set(clip ${cmu}/05_01.bvh)
if(NOT EXISTS ${model} OR NOT EXISTS ${clip} OR NOT EXISTS ${cmu}/02_01.bvh)
  message(STATUS "skipped: needs models/default.nemf and ${cmu}/05_01.bvh, 02_01.bvh")
  return()
endif()

# Error paths.
run(FALSE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/x.bvh)                              # neither --gap nor --every
if(NOT last_err MATCHES "--gap N" OR NOT last_err MATCHES "--every K")
  message(FATAL_ERROR "missing --gap/--every not explained")
endif()
run(FALSE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/x.bvh --gap 10 --every 5)            # both
run(FALSE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/x.bvh --gap 0)
run(FALSE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/x.bvh --gap 128)                     # nothing observed
run(FALSE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/x.bvh --gap abc)
run(FALSE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/x.bvh --every -3)
run(FALSE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/x.bvh --gap 10 --frames 129)         # longer than the clip length
run(FALSE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/x.bvh --gap 10 --frames 1)
run(FALSE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/x.bvh --gap 10 --start -1)
run(FALSE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/x.bvh --gap 10 --start nan)
run(FALSE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/x.bvh --gap 10 --method cubic)
run(FALSE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/x.bvh --gap 10 --iters x)
run(FALSE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/x.bvh --gap 10 --start 4.5)          # 150 frames: too short
if(NOT last_err MATCHES "too short")
  message(FATAL_ERROR "a window past the clip's end is not reported as too short")
endif()
run(FALSE ${NEMF} inbetween ${model} ${cmu}/02_01.bvh -o ${WORK}/x.bvh --gap 10)             # under one window at 30 fps
if(NOT last_err MATCHES "too short")
  message(FATAL_ERROR "a clip shorter than the window is not reported as too short")
endif()
run(FALSE ${NEMF} inbetween ${model} ${WORK}/missing.bvh -o ${WORK}/x.bvh --gap 10)
run(FALSE ${NEMF} inbetween ${SOURCE}/tests/fixtures/small_v1.nemf ${clip} -o ${WORK}/x.bvh --gap 10)
run(FALSE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/no/such/dir/x.bvh --gap 10 --method slerp)
run(FALSE ${NEMF} reconstruct ${model} ${clip} -o ${WORK}/x.bvh --refine -2)

# SLERP with a gap, inertialization with keyframes in a shorter window further into the clip.
run(TRUE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/slerp.bvh --gap 30 --method slerp --report ${WORK}/slerp.json)
if(NOT last_out MATCHES "128 frames" OR NOT last_out MATCHES "L2P")
  message(FATAL_ERROR "inbetween did not report 128 frames and its errors")
endif()
run(TRUE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/inert.bvh --every 10 --method inertialization --start 1
    --frames 64 --report ${WORK}/inert.json)
# NeMF with the mirror average (two solves, a few iterations each) and foot locking.
run(TRUE ${NEMF} inbetween ${model} ${clip} -o ${WORK}/nemf_mirror.bvh --gap 30 --iters 5 --mirror-average --lock-feet
    --report ${WORK}/nemf_mirror.json)

execute_process(COMMAND ${PYTHON} -c [=[
import json, math, sys
work, src_path = sys.argv[1], sys.argv[2]

def load(p):
    lines = open(p).read().replace("\r", "").split("\n")
    names, chans, offsets = [], [], []
    for l in lines:
        t = l.split()
        if t and t[0] in ("ROOT", "JOINT"):
            names.append(t[1])
        elif t and t[0] == "CHANNELS":
            chans.append(t[2:])
    i = next(k for k, l in enumerate(lines) if l.startswith("Frames:"))
    n = int(lines[i].split()[1])
    ft = float(lines[i + 1].split(":")[1])
    rows = [[float(v) for v in l.split()] for l in lines[i + 2:] if l.strip()]
    assert len(rows) == n, p
    return names, chans, n, ft, rows

def axis(a, deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return {"X": [[1, 0, 0], [0, c, -s], [0, s, c]], "Y": [[c, 0, s], [0, 1, 0], [-s, 0, c]],
            "Z": [[c, -s, 0], [s, c, 0], [0, 0, 1]]}[a]

def mul(a, b):
    return [[sum(a[r][k] * b[k][c] for k in range(3)) for c in range(3)] for r in range(3)]

def joint_rot(chans, vals):
    R = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    for ch, v in zip(chans, vals):
        if ch.endswith("rotation"):
            R = mul(R, axis(ch[0].upper(), v))
    return R

def angle(A, B):
    M = mul([list(r) for r in zip(*A)], B)
    vx, vy, vz = M[2][1] - M[1][2], M[0][2] - M[2][0], M[1][0] - M[0][1]
    return math.degrees(math.atan2(0.5 * math.sqrt(vx * vx + vy * vy + vz * vz), 0.5 * (M[0][0] + M[1][1] + M[2][2] - 1)))

src = load(src_path)
model_joints = ["Hips", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "RightUpLeg", "RightLeg", "RightFoot",
                "RightToeBase", "LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head", "LeftArm", "LeftForeArm",
                "LeftHand", "RightArm", "RightForeArm", "RightHand"]
for name, rep in (("slerp", "slerp.json"), ("inert", "inert.json"), ("nemf_mirror", "nemf_mirror.json")):
    names, chans, n, ft, rows = load(work + "/" + name + ".bvh")
    r = json.load(open(work + "/" + rep))
    assert names == src[0] and chans == src[1], name
    assert n == r["frames"] and abs(ft - 1 / 30) < 1e-9, (name, n, ft)
    # Source row of window frame i: T-pose frame dropped, 120 -> 30 fps is every 4th frame.
    step = round(1 / src[3] / 30)
    first = r["start_frame"]
    cols, c0 = [], 0
    for ch in chans:
        cols.append(c0)
        c0 += len(ch)
    worst_deg, worst_mm = 0.0, 0.0
    for i in r["mask"]["observed"]:
        a, b = rows[i], src[4][1 + step * (first + i)]
        for j, nm in enumerate(names):
            if nm not in model_joints:
                continue
            ch = chans[j]
            va, vb = a[cols[j]:cols[j] + len(ch)], b[cols[j]:cols[j] + len(ch)]
            worst_deg = max(worst_deg, angle(joint_rot(ch, va), joint_rot(ch, vb)))
            if j == 0:
                for k, c in enumerate(ch):
                    if c.endswith("position"):
                        worst_mm = max(worst_mm, abs(va[k] - vb[k]) * 0.0254 / 0.45 * 1000)
    print(name, "observed frames: max", worst_deg, "deg,", worst_mm, "mm from the input")
    assert worst_deg <= 0.01 and worst_mm <= 0.1, (name, worst_deg, worst_mm)
    e = r["errors"]
    assert e["hidden_frames"] == r["mask"]["hidden_count"] > 0
    for k in ("l2p", "l2q", "npss", "global_position_cm", "foot_skating_cm"):
        assert e[k] >= 0 and math.isfinite(e[k]), k
    assert e["l2p"] > 0 and e["l2q"] > 0
    assert e["observed_max_rotation_deg"] <= 0.01 and e["observed_max_position_mm"] <= 0.1, e
    assert r["solve"]["total_ms"] > 0
    assert (len(r["solve"]["energy_per_iteration"]) == 5) == (name == "nemf_mirror"), name
    assert r["mirror_average"] == (name == "nemf_mirror"), name
s = json.load(open(work + "/slerp.json"))
assert s["mask"]["kind"] == "gap" and s["mask"]["hidden_count"] == 30 and 49 not in s["mask"]["observed"]
assert s["mask"]["observed"][48] == 48 and s["mask"]["observed"][49] == 79
i = json.load(open(work + "/inert.json"))
assert i["frames"] == 64 and i["start_frame"] == 30 and i["mask"]["observed"] == [0, 10, 20, 30, 40, 50, 60, 63]
print("inbetween outputs ok")
]=] ${WORK} ${clip} RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "inbetween output is wrong")
endif()
