"""MuJoCo baseline for BENCHMARKS.md: our URDF standing on a floor at the same 1 ms step.

Loads model/data/drchubo.urdf with MuJoCo's own URDF importer, gives the pelvis a free joint,
adds a floor (friction 2.0, as our scenes), turns robot self-collisions off (as our simulator
does) and holds every joint with a position servo whose stiffness and damping equal our servo
model's effective PD gains (velocity-motor gain × kp, velocity-motor gain). Prints JSON.
"""
import argparse, json, time

import mujoco

p = argparse.ArgumentParser(description=__doc__)
p.add_argument("urdf")
p.add_argument("--seconds", type=float, default=10.0)
p.add_argument("--dt", type=float, default=0.001)
p.add_argument("--pelvis-height", type=float, default=0.891)
a = p.parse_args()

spec = mujoco.MjSpec.from_file(a.urdf)
spec.option.timestep = a.dt
spec.option.gravity = [0, 0, -9.81]
for g in spec.geoms:
    g.contype, g.conaffinity = 2, 1  # collide with the floor only
floor = spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[10, 10, 0.1])
floor.contype, floor.conaffinity = 1, 2
floor.friction = [2.0, 0.005, 0.0001]
pelvis = spec.body("pelvis")
pelvis.add_freejoint()
pelvis.pos = [0, 0, a.pelvis_height]
kp = 150.0
for j in spec.joints:
    if j.type != mujoco.mjtJoint.mjJNT_HINGE:
        continue
    n = j.name
    gain = 0.5 if ("W" in n or "F" in n) else (5.0 if ("S" in n[1:] or "EB" in n) else 2.0)
    act = spec.add_actuator()
    act.name = n
    act.target = n
    act.trntype = mujoco.mjtTrn.mjTRN_JOINT
    act.set_to_position(kp=gain * kp, kv=gain)
    act.forcelimited = 1
    act.forcerange = [-j.actfrcrange[1] if j.actfrcrange[1] > 0 else -100, j.actfrcrange[1] if j.actfrcrange[1] > 0 else 100]
model = spec.compile()
data = mujoco.MjData(model)
mujoco.mj_forward(model, data)
steps = int(a.seconds / a.dt)
t0 = time.perf_counter()
for _ in range(steps):
    mujoco.mj_step(model, data)
wall = time.perf_counter() - t0
print(json.dumps({
    "engine": "mujoco " + mujoco.__version__, "steps": steps, "dt": a.dt, "wall_s": wall,
    "steps_per_s": steps / wall, "real_time_factor": a.seconds / wall,
    "pelvis_z_end": float(data.qpos[2]), "bodies": model.nbody, "dofs": model.nv,
}))
