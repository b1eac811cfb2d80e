"""`python -m hubo read [--json] [--instance NAME] [--remote E --user U --password-file F]`:
the robot's state, from Python (here, or through a hubo-bridge)."""

from __future__ import annotations

import argparse
import json
import sys

import hubo


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hubo", description=__doc__)
    parser.add_argument("--instance", help='which hubod ($HUBO_INSTANCE, else "hubo")')
    parser.add_argument("--remote", metavar="ENDPOINT", help="through the hubo-bridge at tcp/HOST:7447")
    parser.add_argument("--user", help="user for --remote ($HUBO_USER)")
    parser.add_argument("--password-file", metavar="FILE", help="its password's file, for --remote")
    parser.add_argument("--tls-ca", metavar="FILE", help="the CA of a tls/ bridge")
    sub = parser.add_subparsers(dest="command", required=True)
    read = sub.add_parser("read", help="the latest state: joints of this robot, loop figures")
    read.add_argument("--json", action="store_true", help="the whole state as JSON")
    args = parser.parse_args(argv)
    try:
        robot = hubo.connect(args.instance, args.remote, args.user, args.password_file, args.tls_ca)
        s = robot.state()
    except (hubo.HuboError, ValueError) as e:
        print(f"python -m hubo: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(s.to_dict()))
        return 0
    print(f"{s!r}  flags: {' '.join(s.flags)}")
    print(f"{'joint':<6}{'position':>10}{'command':>10}{'goal':>10}")
    for k, name in enumerate(s.joint_names):
        if s.active[k]:
            print(f"{name:<6}{s.positions[k]:>10.4f}{s.commands[k]:>10.4f}{s.goals[k]:>10.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
