"""hubo viz's bridge to Rerun's Python SDK (run by `hubo viz` and `hubo record --out FILE.rrd`).

Reads batches of log calls as JSON lines on stdin -- what hubo-tools' `viz::Painter` made of the
robot's state: {"robot_time_s": t | null, "cycle": n | null, "logs": [{"path", "archetype",
"args", "static", "partial", "cleared"}]} -- and hands each call to
`rr.log(path, rr.<archetype>(**args))` (`.from_fields` when partial, `.cleared()` when cleared).
It decides nothing about the robot; only where the data goes (a viewer it starts, a running one,
a file) and the viewer's layout. First line on stdout: {"rerun": version, "url": ...}.
"""

import argparse
import json
import sys

import rerun as rr
import rerun.blueprint as rrb


def blueprint(panels: bool) -> rrb.Blueprint:
    """The 3-D robot beside the stability margins, trajectory progress and events; live, the
    time cursor follows the newest frame (a viewer that connects late would otherwise replay
    everything since the start at 1x), in playback (--panels) it starts paused at the start."""
    robot = rrb.Spatial3DView(
        name="robot",
        origin="world",
        # Behind the robot's left shoulder, looking past it at what it faces (+x).
        eye_controls=rrb.EyeControls3D(position=[-1.7, -2.3, 1.9], look_target=[0.45, 0.0, 0.95]),
    )
    side = rrb.Vertical(
        rrb.TimeSeriesView(name="stability margins", origin="stability"),
        rrb.TimeSeriesView(name="trajectory progress", origin="trajectory"),
        rrb.TextLogView(name="events", origin="events"),
    )
    time = rrb.TimePanel(timeline="robot_time", play_state="paused" if panels else "following",
                         state="expanded" if panels else "collapsed")
    return rrb.Blueprint(rrb.Horizontal(robot, side, column_shares=[3, 1]), time,
                         collapse_panels=not panels)


def archetype(name: str, log: dict):
    args = log["args"]
    if name == "ViewCoordinates":
        return getattr(rr.ViewCoordinates, args["name"])
    cls = getattr(rr, name)
    if log.get("cleared"):
        return cls.cleared()
    return cls.from_fields(**args) if log["partial"] else cls(**args)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    where = p.add_mutually_exclusive_group()
    where.add_argument("--connect", metavar="URL", help="a running viewer's or server's gRPC address")
    where.add_argument("--spawn", metavar="PORT", type=int, help="start the native viewer on this gRPC port")
    p.add_argument("--save", metavar="FILE.rrd", help="also (or only) write a recording")
    p.add_argument("--panels", action="store_true", help="show the viewer's side and time panels")
    a = p.parse_args()

    rr.init("hubo-rs")
    bp = blueprint(a.panels)
    sinks = []
    url = None
    if a.connect:
        url = a.connect
        sinks.append(rr.GrpcSink(url))
    elif a.spawn is not None:
        rr.spawn(port=a.spawn, connect=False, hide_welcome_screen=True)
        url = f"rerun+http://127.0.0.1:{a.spawn}/proxy"
        sinks.append(rr.GrpcSink(url))
    if a.save:
        sinks.append(rr.FileSink(a.save))
    if sinks:
        rr.set_sinks(*sinks, default_blueprint=bp)
    else:
        p.error("give --connect, --spawn or --save")
    print(json.dumps({"rerun": rr.__version__, "url": url}), flush=True)

    for n, line in enumerate(sys.stdin, start=1):
        batch = json.loads(line)
        t, cycle = batch.get("robot_time_s"), batch.get("cycle")
        if t is not None:
            rr.set_time("robot_time", duration=t)
        if cycle is not None:
            rr.set_time("cycle", sequence=cycle)
        for log in batch["logs"]:
            try:
                arch = archetype(log["archetype"], log)
                rr.log(log["path"], arch, static=log["static"])
            except Exception as e:  # a bug in hubo's painter: say which call, and stop
                print(f"viz bridge: line {n}: {log['path']} ({log['archetype']}): {e}", file=sys.stderr)
                return 1
    rr.disconnect()
    return 0


if __name__ == "__main__":
    sys.exit(main())
