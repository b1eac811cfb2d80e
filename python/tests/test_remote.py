"""hubo.connect(remote=...): the same Robot through a real hubo-bridge (Zenoh, on loopback here;
the network-namespace tests of the Rust suite cut a real link)."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time

import pytest

import hubo

from conftest import BIN, Process


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_bridge(inst, tmp_path, scheme="tcp", extra=(), tls_ca=None):
    """A bridge beside hubod `inst` for the user `operator`, waited for until a state comes
    through it: (process, endpoint, password file)."""
    users = tmp_path / "users"
    users.write_text("operator:correct-horse\n", encoding="utf-8")
    users.chmod(0o600)
    password = tmp_path / "password"
    password.write_text("correct-horse\n", encoding="utf-8")
    endpoint = f"{scheme}/127.0.0.1:{free_port()}"
    b = Process(
        [str(BIN / "hubo-bridge"), "--instance", inst, "--listen", endpoint, "--users",
         str(users), *extra],
        tmp_path / "bridge.log",
    )
    deadline = time.monotonic() + 30
    while True:
        try:
            r = hubo.connect(inst, remote=endpoint, user="operator", password_file=password,
                             tls_ca=tls_ca)
            r.state(timeout=1.0)
            return b, endpoint, password
        except hubo.HuboError:
            if time.monotonic() > deadline or b.proc.poll() is not None:
                b.stop()
                raise RuntimeError(f"no state through the bridge within 30 s:\n{b.text()}")
            time.sleep(0.2)


@pytest.fixture
def bridge(kinematic, tmp_path):
    """(instance, endpoint, password file) of a bridge beside the kinematic hubod."""
    b, endpoint, password = start_bridge(kinematic, tmp_path)
    yield kinematic, endpoint, password
    b.stop()


def test_a_remote_robot_reads_streams_and_commands_like_a_local_one(bridge):
    inst, endpoint, password = bridge
    robot = hubo.connect(inst, remote=endpoint, user="operator", password_file=password)
    assert robot.remote and not hubo.connect(inst).remote
    s = robot.state()
    assert s.seq > 0 and s.positions.shape == (hubo.NUM_SLOTS,)
    assert robot.next_state().seq > s.seq
    stats = robot.link_stats()
    assert stats["received"] >= 2 and stats["rtt_s"] > 0.0

    # A stream through the bridge moves the joint; checked before it is sent, as locally.
    p = robot.stream()
    with pytest.raises(ValueError, match="outside its limits"):
        p["REB"] = 9.0
    p.mode = "direct"
    p["REB"] = -0.4
    local = hubo.connect(inst)
    deadline = time.monotonic() + 20
    while abs(local.state().joint("REB")["position"] + 0.4) > 0.01:
        assert time.monotonic() < deadline, "REB did not reach -0.4 through the bridge"
        p.send()
        robot.next_state()

    # Commands, with hubod's refusals; e-stop first.
    robot.estop()
    assert local.next_state().estop
    with pytest.raises(hubo.Refused):
        robot.home("REB")
    robot.release()

    # Local only.
    with pytest.raises(hubo.Refused, match="not through hubo-bridge"):
        robot.lockstep()
    with pytest.raises(hubo.Refused, match="not through hubo-bridge"):
        robot.cancel_trajectory()


def test_python_m_hubo_read_through_the_bridge(bridge):
    inst, endpoint, password = bridge
    out = subprocess.run(
        [sys.executable, "-m", "hubo", "--instance", inst, "--remote", endpoint, "--user",
         "operator", "--password-file", str(password), "read", "--json"],
        capture_output=True, text=True, timeout=60, cwd="/",
    )
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["seq"] > 0


def test_a_wrong_password_or_none_is_refused(bridge, tmp_path):
    inst, endpoint, _ = bridge
    wrong = tmp_path / "wrong"
    wrong.write_text("battery-staple\n", encoding="utf-8")
    with pytest.raises(hubo.NoDaemon, match="could not reach hubo-bridge"):
        hubo.connect(inst, remote=endpoint, user="operator", password_file=wrong)
    with pytest.raises(hubo.NoDaemon, match="could not reach hubo-bridge"):
        hubo.connect(inst, remote=endpoint)
    with pytest.raises(ValueError, match="password_file"):
        hubo.connect(inst, remote=endpoint, user="operator")
    with pytest.raises(ValueError, match="remote="):
        hubo.connect(inst, user="operator")


def make_certificates(d) -> tuple[str, str, str]:
    """(CA, certificate, key) for a bridge at 127.0.0.1, made by openssl for this test."""
    ca, ca_key = d / "ca.pem", d / "ca.key"
    cert, key, csr = d / "bridge.pem", d / "bridge.key", d / "bridge.csr"
    ext = d / "ext.cnf"
    ext.write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n", encoding="utf-8")
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    run = lambda *a: subprocess.run(["openssl", *a], check=True, capture_output=True)
    run("req", "-x509", *ec, "-keyout", ca_key, "-out", ca, "-days", "2", "-subj", "/CN=hubo test CA")
    run("req", *ec, "-keyout", key, "-out", csr, "-subj", "/CN=localhost")
    run("x509", "-req", "-in", csr, "-CA", ca, "-CAkey", ca_key, "-CAcreateserial", "-out", cert,
        "-days", "2", "-extfile", ext)
    return str(ca), str(cert), str(key)


def test_tls_with_the_bridge_s_ca_and_refused_without_it(kinematic, tmp_path):
    ca, cert, key = make_certificates(tmp_path)
    b, endpoint, password = start_bridge(
        kinematic, tmp_path, "tls", ("--tls-cert", cert, "--tls-key", key), tls_ca=ca
    )
    try:
        # Without the CA the bridge's certificate is not trusted: no session at all.
        with pytest.raises(hubo.NoDaemon, match="could not reach hubo-bridge"):
            hubo.connect(kinematic, remote=endpoint, user="operator", password_file=password)
    finally:
        b.stop()


def test_the_bridge_refuses_a_users_file_others_can_read_or_a_bad_line(kinematic, tmp_path):
    users = tmp_path / "users"
    for text, mode, reason in [
        ("operator:correct-horse\n", 0o644, "lets others read the passwords"),
        ("operator:correct-horse\noperator2\n", 0o600, "line 2: not `user:password`"),
        ("# nobody yet\n", 0o600, "no `user:password` line"),
    ]:
        users.write_text(text, encoding="utf-8")
        users.chmod(mode)
        out = subprocess.run(
            [str(BIN / "hubo-bridge"), "--instance", kinematic, "--listen",
             f"tcp/127.0.0.1:{free_port()}", "--users", str(users)],
            capture_output=True, text=True, timeout=30,
        )
        assert out.returncode == 2 and reason in out.stderr, out.stderr
