"""Python client of hubo-rs: talk to hubod over its shared memory, as the `hubo` CLI does.

    import hubo
    robot = hubo.connect()            # $HUBO_INSTANCE, else "hubo"
    # or hubo.connect(remote="tcp/robot:7447", user="operator", password_file="~/.hubo-pw")
    s = robot.state()                 # the latest state
    s.positions                       # numpy array, one entry per joint slot
    s.joint("REB")["position"]
    p = robot.pose()
    p["REP"] = -1.57                  # OpenHubo's name for REB
    p.send()
    robot.ctrl("RKN", True)           # board commands; hubod's refusal raises hubo.Refused
    with robot.lockstep() as ls:      # hubod --clock lockstep waits for this controller:
        s = ls.step()                 #   every state seen, each answer in the next cycle

Every joint name is Hubo-ACH's (or OpenHubo's alias); every array of a State is indexed by joint
slot, in the order of hubo.JOINT_NAMES. Errors: hubo.NoDaemon (nothing runs, or it stopped),
hubo.Timeout, hubo.Refused (hubod said no, and why), hubo.TrajectoryFailed, all subclasses of
hubo.HuboError; a bad value raises ValueError, an unknown joint KeyError, before anything is sent.
"""

from __future__ import annotations

import os
from typing import Callable, Optional, Union

from ._hubo import (
    FT_NAMES,
    IMU_NAMES,
    JOINT_NAMES,
    NUM_SLOTS,
    HuboError,
    Lockstep,
    NoDaemon,
    Pose,
    Refused,
    Robot,
    State,
    Timeout,
    TrajectoryFailed,
)

__all__ = [
    "FT_NAMES",
    "IMU_NAMES",
    "JOINT_NAMES",
    "NUM_SLOTS",
    "HuboError",
    "Lockstep",
    "NoDaemon",
    "Pose",
    "Refused",
    "Robot",
    "State",
    "Timeout",
    "TrajectoryFailed",
    "connect",
    "run_trajectory",
]


def connect(
    instance: Optional[str] = None,
    remote: Optional[str] = None,
    user: Optional[str] = None,
    password_file: Optional[Union[str, os.PathLike]] = None,
    tls_ca: Optional[str] = None,
) -> Robot:
    """A connection to hubod on `instance` (default: $HUBO_INSTANCE, else "hubo").

    On this machine by default; with `remote="tcp/HOST:7447"` through the hubo-bridge there, as
    `user` (default: $HUBO_USER) with the password in `password_file`. Over the network a pose is
    a stream (hubod holds its joints when the link drops); trajectories and lock-step raise
    Refused there.
    """
    if remote is not None and user is None:
        user = os.environ.get("HUBO_USER")
    return Robot(instance, remote, user, password_file, tls_ca)


def run_trajectory(
    robot: Robot,
    trajectory: Union[str, os.PathLike],
    wait: bool = True,
    progress: Optional[Callable[[float, float, int], None]] = None,
    goal_time: float = 1.0,
    timeout: Optional[float] = None,
) -> Union[int, dict]:
    """Runs a trajectory file (CSV `t,JOINT,...`, TOML or JSON) inside hubod's loop.

    With `wait`, blocks until it ends and returns its final record (a dict), calling
    `progress(time_s, duration_s, point)` on each state meanwhile; raises TrajectoryFailed if it
    is aborted, cancelled or replaced. Without, returns its id at once (robot.wait_trajectory(id)).
    Cancel it from another connection with robot.cancel_trajectory().
    """
    path = os.fspath(trajectory)
    with open(path, encoding="utf-8") as f:
        text = f.read()
    traj_id = robot.run_trajectory(text, name=path, goal_time=goal_time)
    if not wait:
        return traj_id
    return robot.wait_trajectory(traj_id, progress=progress, timeout=timeout)
