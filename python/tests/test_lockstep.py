"""Lock-step with external clients: every state seen, runs repeatable, a client that dies never
hangs hubod, and the example balance controller the same in lock-step and in real time."""

from __future__ import annotations

import pathlib
import subprocess
import sys
import time

import numpy as np
import pytest

import hubo
from conftest import ROOT, start_hubod

sys.path.insert(0, str(ROOT / "python" / "examples"))
import balance  # noqa: E402

PERIOD = 0.01


def test_a_lockstep_client_receives_every_state_for_10000_cycles(tmp_path):
    inst, d = start_hubod(
        tmp_path, "ls", "--clock", "lockstep", "--lockstep-clients", "1", first_state=False
    )
    try:
        robot = hubo.connect(inst)
        reb = hubo.JOINT_NAMES.index("REB")
        with robot.lockstep() as ls:
            with pytest.raises(ValueError, match="no state yet"):
                ls["REB"] = -0.1
            s = ls.step()
            first = s.seq
            assert first == 1, "hubod waited for its client before its first cycle"
            seen = [s.seq]
            ls.mode = "direct"
            for k in range(10_000):
                if k == 100:
                    # A goal set from this state is hubod's goal in the very next cycle.
                    assert s.goals[reb] == 0.0
                    ls["REB"] = -0.3
                s = ls.step()
                seen.append(s.seq)
                if k == 100:
                    assert s.goals[reb] == -0.3
            assert seen == list(range(first, first + 10_001)), "no state skipped"
            assert s.robot_time == pytest.approx(s.seq * PERIOD, abs=1e-9)
            assert s.positions[reb] == pytest.approx(-0.3)
            assert "lockstep" in s.flags and "lockstep_held" not in s.flags
            assert s.to_dict()["timing"]["lockstep_timeouts"] == 0
    finally:
        d.stop()


def test_lockstep_is_refused_by_a_real_time_hubod(kinematic):
    with pytest.raises(hubo.Refused, match="need `hubod --clock lockstep`"):
        hubo.connect(kinematic).lockstep()


def test_a_lockstep_client_that_dies_is_dropped_and_hubod_runs_on_in_real_time(tmp_path):
    inst, d = start_hubod(
        tmp_path, "die", "--clock", "lockstep", "--lockstep-clients", "1", first_state=False
    )
    dying = f"""
import os, hubo
ls = hubo.connect({inst!r}).lockstep()
for _ in range(50):
    ls.step()
os.kill(os.getpid(), 9)  # no leave: hubod must notice by itself
"""
    try:
        p = subprocess.run([sys.executable, "-c", dying], timeout=60)
        assert p.returncode == -9
        robot = hubo.connect(inst)
        # Dropped after lockstep.answer_timeout_s (2 s), then real time: states keep coming.
        deadline = time.monotonic() + 20
        while "lockstep_held" not in (s := robot.next_state(timeout=5.0)).flags:
            assert time.monotonic() < deadline, "never fell back"
        t0, w0 = s.robot_time, time.monotonic()
        time.sleep(1.0)
        s = robot.next_state(timeout=2.0)
        rate = (s.robot_time - t0) / (time.monotonic() - w0)
        assert 0.5 < rate < 1.5, f"robot time ran at {rate:.2f}× wall time after the fall-back"
        assert s.to_dict()["timing"]["lockstep_timeouts"] == 1
        log = d.text()
        assert "did not answer state 50" in log and "dropped" in log, log
        # A new client: lock-step again, and it sees every state.
        with robot.lockstep() as ls:
            a = ls.step()
            b = ls.step()
            c = ls.step()
            assert (b.seq, c.seq) == (a.seq + 1, a.seq + 2)
            assert "lockstep_held" not in c.flags
        # hubod's log thread writes it within 20 ms or so.
        deadline = time.monotonic() + 5
        while "lock-step again" not in d.text():
            assert time.monotonic() < deadline, d.text()
            time.sleep(0.05)
    finally:
        d.stop()


def lockstep_balance(tmp_path, tag: str, cycles: int) -> list[dict]:
    inst, d = start_hubod(
        tmp_path,
        tag,
        "--backend",
        "sim",
        "--clock",
        "lockstep",
        "--lockstep-clients",
        "1",
        first_state=False,
    )
    try:
        return balance.run_lockstep(hubo.connect(inst), cycles)
    finally:
        d.stop()


def test_the_balance_controller_repeats_exactly_in_lockstep_and_matches_real_time(tmp_path):
    cycles = 300
    a = lockstep_balance(tmp_path, "bal1", cycles)
    b = lockstep_balance(tmp_path, "bal2", cycles)
    assert [x["seq"] for x in a] == list(range(1, cycles + 1))
    assert a == b, "two lock-step runs gave different states"
    # It did something: the lean taken back, the centre of pressure near the ankles.
    final = a[-1]["rap"]
    assert max(x["rap"] for x in a) > 0.5 * balance.LEAN, "it leaned first"
    assert final < 0.5 * balance.LEAN and abs(a[-1]["torque"]) < 2.0, a[-1]
    # The same controller as a real-time stream: the same result within the noise of its
    # late cycles (a state missed now and then on this shared machine).
    inst, d = start_hubod(tmp_path, "balrt", "--backend", "sim")
    try:
        rt, missed = balance.run_realtime(hubo.connect(inst), cycles)
    finally:
        d.stop()
    assert missed < cycles // 4, f"{missed} states missed in real time"
    assert rt[-1]["rap"] == pytest.approx(final, abs=0.005), (rt[-1], a[-1])
    assert rt[-1]["torque"] == pytest.approx(a[-1]["torque"], abs=1.0)


def test_the_balance_example_runs_from_the_command_line(tmp_path):
    inst, d = start_hubod(
        tmp_path, "balcli", "--backend", "sim", "--clock", "lockstep", "--lockstep-clients", "1",
        first_state=False,
    )
    try:
        out = subprocess.run(
            [sys.executable, str(ROOT / "python/examples/balance.py"), "--instance", inst,
             "--lockstep", "--seconds", "1"],
            capture_output=True, text=True, timeout=120,
        )
        assert out.returncode == 0, out.stderr
        assert "lock-step: 100 states (0 missed)" in out.stdout
    finally:
        d.stop()
