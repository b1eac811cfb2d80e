"""Real-time factor of hubod's sim backend in lock-step, beside MuJoCo building the same world
from the same URDF and scene at the same 1 ms step, one after the other in the same run, for
three scenarios: standing at home; standing while the arms and waist move (`hubo demo`); standing
on the ladder's first rung with the palms on a rung. Usage: scripts/bench-sim.sh [--seconds S]
[--json] [--config FILE] [--only NAME]."""
import argparse, json, os, re, subprocess, sys, time

p = argparse.ArgumentParser(description=__doc__)
p.add_argument("--bin", default="target/release", help="folder with hubod, hubo and the scene_json example")
p.add_argument("--python", default=sys.executable, help="a python with mujoco installed")
p.add_argument("--seconds", type=float, default=10.0)
p.add_argument("--json", action="store_true")
p.add_argument("--config", help="hubod config file for our runs (e.g. a [sim] table)")
p.add_argument("--only", choices=["standing", "arms", "ladder"])
a = p.parse_args()
here = os.path.dirname(os.path.abspath(__file__))
root = os.path.dirname(os.path.dirname(here))

# Our arm motion: `hubo demo` holds each pose this long in wall time; in lock-step at ~6× real
# time that is ~2.5 s simulated, and MuJoCo's scripted copy holds each pose 2.5 s simulated.
DEMO_HOLD_WALL_S = 0.4
MUJOCO_ARM_HOLD_S = 2.5
SCENARIOS = {
    "standing": {"title": "standing at home", "scene": None, "arms": False},
    "arms": {"title": "standing, arms and waist moving (hubo demo)", "scene": None, "arms": True},
    "ladder": {"title": "on the ladder's first rung, palms on a rung", "scene": "sim-backend/scenes/ladder-on-rung.toml", "arms": False},
}

def ours(sc):
    inst = f"benchsim{os.getpid()}"
    cmd = [f"{a.bin}/hubod", "--backend", "sim", "--clock", "lockstep", "--duration", str(a.seconds), "--no-rt", "--instance", inst]
    cmd += ["--scene", os.path.join(root, sc["scene"])] if sc["scene"] else []
    cmd += ["--config", a.config] if a.config else []
    daemon = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, env={**os.environ, "NO_COLOR": "1"})
    if sc["arms"]:
        while daemon.poll() is None:
            subprocess.run([f"{a.bin}/hubo", "--instance", inst, "demo", "--hold", str(DEMO_HOLD_WALL_S)], capture_output=True)
            time.sleep(0.05)
    err = daemon.communicate()[1]
    if daemon.returncode != 0:
        sys.exit(f"hubod failed:\n{err}")
    m = re.search(r"robot_time_s=([0-9.e+-]+) wall_s=([0-9.e+-]+) real_time_factor=([0-9.e+-]+)", re.sub(r"\x1b\[[0-9;]*m", "", err))
    if not m:
        sys.exit("no summary line from hubod:\n" + err)
    robot, wall, rtf = map(float, m.groups())
    return {"engine": "hubo-rs sim (rapier3d 0.36" + (f", {a.config}" if a.config else ", defaults") + ")", "wall_s": wall,
            "steps_per_s": robot / 0.001 / wall, "real_time_factor": rtf}

def mujoco(sc):
    scene = subprocess.run([f"{a.bin}/examples/scene_json"] + ([os.path.join(root, sc["scene"])] if sc["scene"] else []),
                           capture_output=True, text=True, check=True).stdout
    path = os.path.join(root, "target", f"bench-scene-{os.getpid()}.json")
    with open(path, "w") as f:
        f.write(scene)
    try:
        cmd = [a.python, os.path.join(here, "mujoco_baseline.py"), os.path.join(root, "model/data/drchubo.urdf"),
               "--scene-json", path, "--seconds", str(a.seconds)]
        cmd += ["--arm-hold", str(MUJOCO_ARM_HOLD_S)] if sc["arms"] else []
        out = subprocess.run(cmd, capture_output=True, text=True)
        if out.returncode != 0:
            sys.exit("mujoco_baseline.py failed:\n" + out.stderr)
    finally:
        os.remove(path)
    return json.loads(out.stdout.strip().splitlines()[-1])

results = []
names = [a.only] if a.only else list(SCENARIOS)
for i, name in enumerate(names):
    sc = SCENARIOS[name]
    print(f"[{i + 1}/{len(names)}] {sc['title']}: hubo-rs, then MuJoCo ...", file=sys.stderr, flush=True)
    rows = [ours(sc), mujoco(sc)]
    results.append({"scenario": name, "title": sc["title"], "results": rows, "ours_over_mujoco": rows[0]["steps_per_s"] / rows[1]["steps_per_s"]})

if a.json:
    print(json.dumps({"seconds": a.seconds, "dt": 0.001, "scenarios": results}, indent=2))
else:
    print(f"{a.seconds} s simulated at 1 ms steps, one process at a time")
    for r in results:
        print(r["title"])
        for row in r["results"]:
            end = f"  pelvis z at the end {row['pelvis_z_end']:.3f} m" if "pelvis_z_end" in row else ""
            print(f"  {row['engine']:<50} {row['steps_per_s']:>9.0f} steps/s  {row['real_time_factor']:>6.2f}x real time{end}")
        print(f"  ours / MuJoCo = {r['ours_over_mujoco']:.3f}")
