"""Real-time factor of hubod's sim backend in lock-step, beside MuJoCo loading the same URDF with
the same 1 ms step, in the same run. Usage: scripts/bench-sim.sh [--seconds S] [--json]."""
import argparse, json, os, re, subprocess, sys

p = argparse.ArgumentParser(description=__doc__)
p.add_argument("--hubod", default="target/release/hubod")
p.add_argument("--python", default=sys.executable, help="a python with mujoco installed")
p.add_argument("--seconds", type=float, default=10.0)
p.add_argument("--json", action="store_true")
p.add_argument("--config", help="hubod config file for our run (e.g. a [sim] table with solver_iterations)")
a = p.parse_args()

def ours():
    out = subprocess.run(
        [a.hubod, "--backend", "sim", "--clock", "lockstep", "--duration", str(a.seconds), "--no-rt",
         "--instance", f"benchsim{os.getpid()}"] + (["--config", a.config] if a.config else []),
        capture_output=True, text=True, check=True, env={**os.environ, "NO_COLOR": "1"})
    m = re.search(r"robot_time_s=([0-9.e+-]+) wall_s=([0-9.e+-]+) real_time_factor=([0-9.e+-]+)", re.sub(r"\x1b\[[0-9;]*m", "", out.stderr))
    if not m:
        sys.exit("no summary line from hubod:\n" + out.stderr)
    robot, wall, rtf = map(float, m.groups())
    return {"engine": "hubo-rs sim (rapier3d 0.36" + (f", {a.config}" if a.config else ", defaults") + ")", "wall_s": wall,
            "steps_per_s": robot / 0.001 / wall, "real_time_factor": rtf}

def mujoco():
    out = subprocess.run([a.python, os.path.join(os.path.dirname(__file__), "mujoco_standing.py"),
                          "model/data/drchubo.urdf", "--seconds", str(a.seconds)],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])

rows = [ours(), mujoco()]
ratio = rows[0]["steps_per_s"] / rows[1]["steps_per_s"]
if a.json:
    print(json.dumps({"scenario": "standing at home", "seconds": a.seconds, "dt": 0.001, "results": rows, "ours_over_mujoco": ratio}, indent=2))
else:
    print(f"standing at home, {a.seconds} s simulated at 1 ms steps, one process each")
    for r in rows:
        print(f"  {r['engine']:<50} {r['steps_per_s']:>9.0f} steps/s  {r['real_time_factor']:>6.2f}x real time")
    print(f"  ours / MuJoCo = {ratio:.3f}")
