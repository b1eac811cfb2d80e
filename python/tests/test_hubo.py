"""The Python package against real hubod processes: state, poses and streams, commands,
trajectories, stability, and bad input raising clear exceptions."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest

import hubo
from conftest import BIN, Process, unique_instance


def wait_for(robot: hubo.Robot, ok, what: str, timeout: float = 10.0) -> hubo.State:
    deadline = time.monotonic() + timeout
    while True:
        s = robot.next_state(timeout=2.0)
        if ok(s):
            return s
        assert time.monotonic() < deadline, f"{what}: last state {s.to_dict()['joints'][:3]}"


def slot(name: str) -> int:
    return hubo.JOINT_NAMES.index(name)


def test_no_daemon_raises_no_daemon_naming_the_instance():
    inst = unique_instance("none")
    with pytest.raises(hubo.NoDaemon, match=f"no hubod is running on instance '{inst}'"):
        hubo.connect(inst)
    assert issubclass(hubo.NoDaemon, hubo.HuboError)


def test_the_state_is_typed_and_its_arrays_are_numpy(kinematic):
    robot = hubo.connect(kinematic)
    s = robot.state()
    assert s.backend == "kinematic" and "running" in s.flags and not s.estop
    for name in ("positions", "velocities", "commands", "goals", "lower", "upper"):
        a = getattr(s, name)
        assert isinstance(a, np.ndarray) and a.shape == (hubo.NUM_SLOTS,) and a.dtype == np.float64
    assert s.active.dtype == np.bool_ and s.active.sum() > 20
    assert s.ft.shape == (4, 6) and s.imu.shape == (3, 6)
    reb = s.joint("REB")
    assert reb["name"] == "REB" and "active" in reb["flags"]
    assert reb["lower"] == s.lower[slot("REB")]
    d = s.to_dict()
    assert d["seq"] == s.seq and d["backend"] == "kinematic"
    # Blocking for the next state: every call a newer cycle, robot time going forward.
    a = robot.next_state()
    b = robot.next_state()
    assert b.seq > a.seq and b.robot_time > a.robot_time
    assert "cycle" in repr(b)


def test_a_pose_moves_joints_by_hubo_ach_and_openhubo_names(kinematic):
    robot = hubo.connect(kinematic)
    p = robot.pose()
    p["REP"] = -0.5  # OpenHubo's name for REB
    p["LEB"] = -0.3
    assert sorted(p.joints()) == ["LEB", "REB"] and p["REB"] == -0.5
    p.send()
    s = wait_for(
        robot,
        lambda s: abs(s.positions[slot("REB")] + 0.5) < 0.01
        and abs(s.positions[slot("LEB")] + 0.3) < 0.01,
        "REB and LEB at their goals",
    )
    assert s.goals[slot("REB")] == pytest.approx(-0.5)


def test_bad_input_raises_before_anything_is_sent(kinematic):
    robot = hubo.connect(kinematic)
    p = robot.pose()
    with pytest.raises(KeyError, match="XYZ"):
        p["XYZ"] = 0.1
    with pytest.raises(ValueError, match="joint REB = NaN: not a finite number"):
        p["REB"] = float("nan")
    with pytest.raises(ValueError, match="joint REB = inf"):
        p["REB"] = math.inf
    s = robot.state()
    lo, hi = s.lower[slot("REB")], s.upper[slot("REB")]
    with pytest.raises(ValueError, match=rf"joint REB = 5: outside its limits \[{lo}, {hi}\]"):
        p["REB"] = 5.0
    inactive = next(n for k, n in enumerate(s.joint_names) if not s.active[k] and n != "N/A")
    with pytest.raises(ValueError, match=f"joint {inactive}: not a joint of this robot"):
        p[inactive] = 0.0
    assert p.joints() == [], "nothing was set"
    with pytest.raises(ValueError, match="mode 'fast'"):
        p.mode = "fast"
    with pytest.raises(ValueError, match="timeout = -1"):
        robot.state(timeout=-1)
    # hubod's own checks, raised with its reason: a value out of range, a command the
    # backend cannot do.
    with pytest.raises(ValueError, match="beep seconds = 100: must be 0.1-25.5"):
        robot.beep("LSP", seconds=100)
    with pytest.raises(hubo.Refused, match="no boards"):
        robot.home("all")
    with pytest.raises(ValueError, match="give kp, kd and max_pwm together"):
        robot.comply("LSP", True, kp=80)
    with pytest.raises(ValueError, match="not an FT sensor"):
        robot.null_ft("XXFT")
    with pytest.raises(hubo.Refused, match="only the simulated robot can be pushed"):
        robot.push(x=10)
    with pytest.raises(ValueError, match="push.z = NaN"):
        robot.push(z=float("nan"))


def test_estop_holds_and_refuses_references_until_release(kinematic):
    robot = hubo.connect(kinematic)
    assert "e-stop engaged" in robot.estop()
    s = wait_for(robot, lambda s: s.estop, "e-stop in state")
    held = s.positions[slot("REB")]
    p = robot.pose()
    p["REB"] = -1.0
    p.send()
    time.sleep(0.3)
    s = robot.next_state()
    assert s.positions[slot("REB")] == pytest.approx(held, abs=1e-6)
    assert s.to_dict()["rejections"]["estop_active"] >= 1
    assert "released" in robot.release()
    wait_for(robot, lambda s: not s.estop, "released")


def test_a_stream_that_goes_silent_is_held_where_its_joints_are(kinematic):
    robot = hubo.connect(kinematic)
    st = robot.stream()
    st["REB"] = -2.0
    st.send()  # once, then silence: hubod holds REB where it is after ref_timeout_s
    s = wait_for(
        robot,
        lambda s: s.to_dict()["rejections"]["stale_source"] >= 1,
        "the stream declared stale",
    )
    time.sleep(0.5)
    later = robot.next_state()
    reb = slot("REB")
    assert later.positions[reb] > -1.9, "it did not go on to the stream's goal"
    assert later.positions[reb] == pytest.approx(s.positions[reb], abs=0.05)


def test_trajectories_run_report_progress_fail_and_cancel(kinematic, tmp_path):
    robot = hubo.connect(kinematic)
    f = tmp_path / "arm.csv"
    f.write_text("t,REB\n0,0\n0.6,-0.4\n1.2,-0.2\n")
    seen = []
    done = hubo.run_trajectory(robot, f, progress=lambda t, d, k: seen.append((t, d, k)))
    assert done["status"] == "succeeded" and done["duration_s"] == pytest.approx(1.2)
    assert len(seen) > 3 and seen[-1][2] == 3
    assert all(b[0] >= a[0] for a, b in zip(seen, seen[1:])), "progress goes forward"
    # Refused by hubod, with the point and the reason.
    bad = "t,REB\n0,0\n1,-9\n"
    with pytest.raises(hubo.Refused, match="point 2"):
        robot.run_trajectory(bad)
    with pytest.raises(ValueError, match="bad.csv:2:3: 'abc' is not a number"):
        robot.run_trajectory("t,REB\n0,abc\n", name="bad.csv")
    assert "valid" in robot.check_trajectory("t,LEB\n0,0\n1,-0.2\n")
    # Cancelled: waiting raises, the joints hold.
    long = "t,REB\n0,-0.2\n5,-1.2\n"
    tid = robot.run_trajectory(long)
    time.sleep(0.5)
    robot.cancel_trajectory()
    with pytest.raises(hubo.TrajectoryFailed, match="cancelled"):
        robot.wait_trajectory(tid, timeout=10)


def test_python_m_hubo_read_prints_the_joints_and_json(kinematic):
    out = subprocess.run(
        [sys.executable, "-m", "hubo", "--instance", kinematic, "read"],
        capture_output=True, text=True, timeout=30,
    )
    assert out.returncode == 0, out.stderr
    assert "REB" in out.stdout and "kinematic" in out.stdout
    out = subprocess.run(
        [sys.executable, "-m", "hubo", "--instance", kinematic, "read", "--json"],
        capture_output=True, text=True, timeout=30,
    )
    assert json.loads(out.stdout)["backend"] == "kinematic"
    out = subprocess.run(
        [sys.executable, "-m", "hubo", "--instance", unique_instance("gone"), "read"],
        capture_output=True, text=True, timeout=30,
    )
    assert out.returncode == 2 and "no hubod is running" in out.stderr


def test_the_simulated_robot_reports_feet_forces_contacts_and_its_stability(sim, tmp_path):
    robot = hubo.connect(sim)
    s = wait_for(robot, lambda s: "r_foot_pad" in s.contacts, "the feet on the floor", 30)
    assert s.backend == "sim"
    rfft, lfft = hubo.FT_NAMES.index("RFFT"), hubo.FT_NAMES.index("LFFT")
    weight = s.ft[rfft, 2] + s.ft[lfft, 2]
    assert np.isfinite(s.ft[rfft]).all() and abs(weight) > 100, s.ft
    assert len(s.contacts["r_foot_pad"]) >= 3
    with pytest.raises(hubo.HuboError, match="no hubo-stability is running"):
        robot.stability()
    st = Process(
        [str(BIN / "hubo-stability"), "--instance", sim], tmp_path / "stability.log"
    )
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                r = hubo.connect(sim).stability(timeout=2.0)
                break
            except hubo.HuboError:
                assert time.monotonic() < deadline, st.text()
                time.sleep(0.2)
        assert r["methods"]["exact"]["stable"] is True, r
        assert r["contacts"] >= 6
    finally:
        st.stop()
