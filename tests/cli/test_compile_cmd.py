"""`lidarinspect compile --backend tvm`: builds, compares with eager here, cross-compiles for a robot,
and refuses what cannot work (an unknown backend, tuning a robot target with no device, no tracker)."""

from __future__ import annotations

import json
import socket

import pytest

from lidarinspect.cli.main import main

pytest.importorskip("tvm", reason="the tvm extra is installed by the test set-up (pip install -e '.[test]')")
pytestmark = pytest.mark.tvm  # TVM tests run in their own process (see tests/deploy/test_tvm.py)


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("LIDARINSPECT_CACHE", str(tmp_path / "cache"))


def test_builds_here_and_reports_speed_and_parity_against_eager(capsys):
    assert main(["compile", "--model", "robotnet-catenary", "--points", "48", "--batch", "2"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "robotnet at 2×48×3" in out and "-untuned.so" in out and "0 trials" in out
    assert "labels identical 100.00 %" in out and "× eager" in out


def test_cross_compiles_for_the_jetson_with_the_contract_beside_it(tmp_path, capsys):
    out = tmp_path / "robot" / "robotnet-tx2.so"
    assert main(["compile", "--target", "jetson-tx2", "--points", "32", "--batch", "1", "-o", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x7fELF" and int.from_bytes(out.read_bytes()[18:20], "little") == 183
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["shape"] == [1, 32, 3] and "aarch64-linux-gnu" in meta["target"] and not meta["runs_here"]
    assert meta["contract"]["schema"]["name"] == "catenary"
    assert "here:" not in capsys.readouterr().out  # an aarch64 library is not run on this machine


@pytest.mark.parametrize(("args", "message"), [
    (["--backend", "tensorrt"], "unknown compile backend"),
    (["--target", "jetson-tx2", "--trials", "5"], "--rpc-tracker"),
    (["--rpc-tracker", "localhost", "--device-key", "tx2", "--trials", "1"], "HOST:PORT"),
    (["--rpc-tracker", "localhost:9190", "--trials", "1"], "--device-key"),
    (["--target", "llvm mcpu=native"], "-key=value"),
])
def test_bad_options_are_refused_with_exit_2(args, message, capsys):
    assert main(["compile", *args]) == 2
    assert message in capsys.readouterr().err


def test_a_tracker_that_does_not_answer_is_a_remote_error(capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed once the block ends: nothing listens there
    assert main(["compile", "--points", "32", "--batch", "1", "--trials", "2", "--rpc-tracker", f"127.0.0.1:{port}",
                 "--device-key", "tx2"]) == 12
    assert "python -m tvm.exec.rpc_tracker" in capsys.readouterr().err
