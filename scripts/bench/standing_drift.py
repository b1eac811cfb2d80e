"""How much the simulated robot creeps and turns while standing: starts `hubod --backend sim`
(real-time clock) with an optional config, samples `hubo read --json` once a second and prints
robot time, yaw (degrees) and pelvis position. Used to choose the servo settings in [sim].

    python3 scripts/bench/standing_drift.py --config my-sim.toml --samples 20 [--json]
"""
import argparse, json, math, os, subprocess, time

p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
p.add_argument("--config", help="hubod config file (its [sim] table)")
p.add_argument("--samples", type=int, default=10)
p.add_argument("--bin", default="target/debug", help="folder with hubod and hubo")
p.add_argument("--json", action="store_true")
a = p.parse_args()
inst = f"drift{os.getpid()}"
cmd = [f"{a.bin}/hubod", "--backend", "sim", "--no-rt", "--instance", inst] + (["--config", a.config] if a.config else [])
daemon = subprocess.Popen(cmd, stderr=subprocess.DEVNULL)
rows = []
try:
    time.sleep(1.5)
    for _ in range(a.samples):
        out = subprocess.run([f"{a.bin}/hubo", "--instance", inst, "read", "--json"], capture_output=True, text=True, check=True)
        v = json.loads(out.stdout)
        x, y, z, w = v["base"]["orientation_xyzw"]
        yaw = math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
        rows.append({"robot_time_s": v["robot_time_s"], "yaw_deg": yaw, "pelvis": v["base"]["position"]})
        if not a.json:
            print(f"t {v['robot_time_s']:6.1f} s  yaw {yaw:+7.3f} deg  pelvis {[round(c, 4) for c in v['base']['position']]}")
        time.sleep(1)
finally:
    daemon.terminate()
    daemon.wait()
if a.json:
    print(json.dumps(rows, indent=2))
