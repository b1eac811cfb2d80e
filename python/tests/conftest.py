"""Fixtures: real hubod (and hubo-stability) processes from this checkout's build, each on an
instance of its own, stopped after the test. HUBO_BIN_DIR overrides where the binaries are
(default: target/debug of this checkout)."""

from __future__ import annotations

import os
import pathlib
import subprocess
import time
import uuid

import pytest

import hubo

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = pathlib.Path(os.environ.get("HUBO_BIN_DIR", ROOT / "target" / "debug"))


def unique_instance(tag: str) -> str:
    return f"py{tag}{uuid.uuid4().hex[:8]}"


class Process:
    """A child process with its stderr in a file, killed at the end."""

    def __init__(self, args: list[str], log: pathlib.Path):
        self.log = log
        self.proc = subprocess.Popen(
            args, stdout=subprocess.DEVNULL, stderr=open(log, "w", encoding="utf-8")
        )

    def text(self) -> str:
        return self.log.read_text(encoding="utf-8", errors="replace")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def start_hubod(
    tmp_path: pathlib.Path, tag: str, *extra: str, first_state: bool = True
) -> tuple[str, Process]:
    """hubod on a fresh instance, waited for until its state is readable (or, without
    `first_state`, until its channels exist: a lock-step hubod waits for its clients first)."""
    inst = unique_instance(tag)
    d = Process(
        [str(BIN / "hubod"), "--instance", inst, "--no-rt", *extra], tmp_path / f"{inst}.log"
    )
    deadline = time.monotonic() + 30
    while True:
        if d.proc.poll() is not None:
            raise RuntimeError(f"hubod exited at start:\n{d.text()}")
        try:
            r = hubo.connect(inst)
            if first_state:
                r.state(timeout=0.5)
            return inst, d
        except hubo.HuboError:
            if time.monotonic() > deadline:
                d.stop()
                raise RuntimeError(f"hubod published no state within 30 s:\n{d.text()}")
            time.sleep(0.1)


@pytest.fixture
def kinematic(tmp_path):
    """The instance of a hubod running the kinematic robot."""
    inst, d = start_hubod(tmp_path, "k")
    yield inst
    d.stop()


@pytest.fixture
def sim(tmp_path):
    """The instance of a hubod running the physics simulator (the robot standing on a floor)."""
    inst, d = start_hubod(tmp_path, "s", "--backend", "sim")
    yield inst
    d.stop()
