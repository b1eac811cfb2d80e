"""MuJoCo baseline for BENCHMARKS.md §3: our URDF in the same world at the same 1 ms step.

Loads model/data/drchubo.urdf with MuJoCo's own URDF importer, gives the pelvis a free joint,
builds the scene from `cargo run -p hubo-model --example scene_json -- SCENE` (same boxes and
cylinders, same friction), starts at the scene's start pose, turns robot self-collisions off (as
our simulator does) and holds every joint with a position servo of our servo model's effective
PD gains (velocity-loop gain × kp, velocity-loop gain), torque-limited like ours. With --arm-hold
the arms and waist cycle through `hubo demo`'s four poses, each held that long (simulated time),
moving toward each at 2 rad/s.
Prints JSON.
"""
import argparse, json, math, time

import mujoco

p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
p.add_argument("urdf")
p.add_argument("--scene-json", required=True, help="output of the scene_json example")
p.add_argument("--seconds", type=float, default=10.0)
p.add_argument("--dt", type=float, default=0.001)
p.add_argument("--arm-hold", type=float, help="cycle hubo demo's poses, this many s each")
p.add_argument("--home-pelvis-height", type=float, default=0.891)
a = p.parse_args()
scene = json.load(open(a.scene_json))

# Mirrors hubo-sim's defaults ([sim] in daemon/hubod.example.toml).
KP = 150.0
GAIN = {"legs": 100.0, "arms": 20.0, "hands": 0.5}

def group(name):
    if name == "WST":
        return "legs"
    if "F1" in name or "F2" in name or name[1:2] == "W":
        return "hands"
    if name[1:2] in ("S", "E"):
        return "arms"
    return "legs"

spec = mujoco.MjSpec.from_file(a.urdf)
spec.option.timestep = a.dt
spec.option.gravity = [0, 0, -9.81]
# Actuator damping implicit, as our multibody damping is (explicit Euler is unstable at these gains).
spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
for g in spec.geoms:
    g.contype, g.conaffinity = 2, 1  # robot geoms collide with the scene only
for s in scene["shapes"]:
    (kind, size), = s["geometry"].items()
    geom = spec.worldbody.add_geom()
    geom.type = {"box": mujoco.mjtGeom.mjGEOM_BOX, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
                 "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE, "sphere": mujoco.mjtGeom.mjGEOM_SPHERE}[kind]
    geom.size = size + [0.0] * (3 - len(size))
    geom.pos = s["pos"]
    geom.quat = s["quat_wxyz"]
    geom.friction = [s["friction"], 0.005, 0.0001]
    geom.contype, geom.conaffinity = 1, 2
spec.body("pelvis").add_freejoint()
for j in spec.joints:
    if j.type != mujoco.mjtJoint.mjJNT_HINGE:
        continue
    gain = GAIN[group(j.name)]
    act = spec.add_actuator()
    act.name = j.name
    act.target = j.name
    act.trntype = mujoco.mjtTrn.mjTRN_JOINT
    act.set_to_position(kp=gain * KP, kv=gain)
    limit = j.actfrcrange[1] if j.actfrcrange[1] > 0 else 100.0
    act.forcelimited = 1
    act.forcerange = [-limit, limit]
model = spec.compile()
data = mujoco.MjData(model)

start = scene["start"]
base = start["base"] or [0.0, 0.0, a.home_pelvis_height, 0.0, 0.0, 0.0]
x, y, z, roll, pitch, yaw = base
cr, sr, cp, sp, cy, sy = (math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), math.sin(pitch / 2), math.cos(yaw / 2), math.sin(yaw / 2))
data.qpos[0:7] = [x, y, z, cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]
for name, value in start["joints"].items():
    data.joint(name).qpos[0] = value
    data.actuator(name).ctrl[0] = value
mujoco.mj_forward(model, data)

POSES = [{"REB": -1.57, "LEB": -1.57}, {"RSP": -1.2, "REB": -0.6, "WST": 0.5},
         {"LSP": -1.2, "LEB": -0.6, "RSP": 0.0, "REB": 0.0, "WST": -0.5},
         {"LSP": 0.0, "LEB": 0.0, "RSP": 0.0, "REB": 0.0, "WST": 0.0}]
# Like hubod's slew limiter, the targets move toward each pose at a bounded speed.
SLEW = 2.0 * a.dt  # rad per step
goals = {}
steps = int(round(a.seconds / a.dt))
t0 = time.perf_counter()
for k in range(steps):
    if a.arm_hold and k % int(round(a.arm_hold / a.dt)) == 0:
        goals.update(POSES[(k // int(round(a.arm_hold / a.dt))) % len(POSES)])
    for name, goal in goals.items():
        ctrl = data.actuator(name).ctrl
        ctrl[0] += max(-SLEW, min(SLEW, goal - ctrl[0]))
    mujoco.mj_step(model, data)
wall = time.perf_counter() - t0
print(json.dumps({
    "engine": "mujoco " + mujoco.__version__, "steps": steps, "dt": a.dt, "wall_s": wall,
    "steps_per_s": steps / wall, "real_time_factor": a.seconds / wall,
    "pelvis_z_end": float(data.qpos[2]), "bodies": model.nbody, "dofs": model.nv, "contacts_end": int(data.ncon),
}))
