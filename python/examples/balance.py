"""An ankle controller from the foot FT sensors, run by hubod in lock-step or in real time.

It starts the robot leaning (both ankles pitched by LEAN) and brings the centre of pressure back
under the ankles: the ankle pitch integrates the feet's ankle torque about y, low-passed
(`AnkleController`, a few lines). The same lines run as a lock-step client (hubod waits for
every answer: every state seen, the run repeatable to the bit) or as a stream in real time (the
same result, within the noise of late cycles).

    hubod --backend sim --clock lockstep --lockstep-clients 1 --instance bal &
    python python/examples/balance.py --instance bal --lockstep [--seconds 3] [--json]
    hubod --backend sim --instance bal2 &
    python python/examples/balance.py --instance bal2 [--json]
"""

from __future__ import annotations

import argparse
import json
import sys

import hubo

LEAN = 0.03  # rad: the ankles' pitch the run starts from
KI = 0.005  # rad/s of ankle pitch per N·m of ankle torque
ALPHA = 0.05  # the torque's low-pass per 10 ms cycle (a time constant of 0.2 s)
DT = 0.01  # hubod's period, s
RFFT, LFFT = hubo.FT_NAMES.index("RFFT"), hubo.FT_NAMES.index("LFFT")
TY = 4  # columns of State.ft: fx, fy, fz, tx, ty, tz
RAP, LAP = hubo.JOINT_NAMES.index("RAP"), hubo.JOINT_NAMES.index("LAP")


def ankle_torque(s: hubo.State) -> float:
    """The feet's mean torque about y, N·m (0 when the CoP is under the ankles)."""
    return float(0.5 * (s.ft[RFFT, TY] + s.ft[LFFT, TY]))


class AnkleController:
    """Ankle pitch from the feet's torque: low-pass it, integrate it away."""

    def __init__(self) -> None:
        self.pitch = LEAN
        self.torque = 0.0

    def goal(self, s: hubo.State) -> float:
        self.torque += ALPHA * (ankle_torque(s) - self.torque)
        self.pitch -= KI * DT * self.torque
        return self.pitch


def record(s: hubo.State) -> dict:
    return {
        "seq": s.seq,
        "t": s.robot_time,
        "rap": float(s.positions[RAP]),
        "lap": float(s.positions[LAP]),
        "torque": ankle_torque(s),
    }


def run_lockstep(robot: hubo.Robot, cycles: int) -> list[dict]:
    """`cycles` states in lock-step: each answered before hubod takes the next cycle."""
    out, ctl = [], AnkleController()
    with robot.lockstep() as ls:
        s = ls.step()
        for _ in range(cycles):
            out.append(record(s))
            g = ctl.goal(s)
            ls["RAP"] = g
            ls["LAP"] = g
            s = ls.step()
    return out


def run_realtime(robot: hubo.Robot, cycles: int) -> tuple[list[dict], int]:
    """`cycles` states in real time (a stream); also how many states it missed."""
    out, missed, ctl = [], 0, AnkleController()
    stream = robot.stream()
    s = robot.next_state()
    for _ in range(cycles):
        out.append(record(s))
        g = ctl.goal(s)
        stream["RAP"] = g
        stream["LAP"] = g
        stream.send()
        n = robot.next_state(timeout=2.0)
        missed += n.seq - s.seq - 1
        s = n
    return out, missed


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instance", help='which hubod ($HUBO_INSTANCE, else "hubo")')
    ap.add_argument("--lockstep", action="store_true", help="join hubod's lock-step (it must run --clock lockstep)")
    ap.add_argument("--seconds", type=float, default=3.0, help="robot time to run, s (default 3)")
    ap.add_argument("--json", action="store_true", help="the run as JSON (every state's ankles and torque)")
    args = ap.parse_args(argv)
    try:
        robot = hubo.connect(args.instance)
        cycles = round(args.seconds / 0.01)
        if args.lockstep:
            run, missed = run_lockstep(robot, cycles), 0
        else:
            run, missed = run_realtime(robot, cycles)
    except hubo.HuboError as e:
        print(f"balance.py: {e}", file=sys.stderr)
        return 2
    last = run[-1]
    if args.json:
        print(json.dumps({"lockstep": args.lockstep, "missed": missed, "states": run}))
    else:
        print(
            f"{'lock-step' if args.lockstep else 'real time'}: {len(run)} states ({missed} missed), "
            f"ankles {last['rap']:.4f} / {last['lap']:.4f} rad, ankle torque {last['torque']:.2f} N·m"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
