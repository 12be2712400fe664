"""The link's commands as a user runs them: `teleop diag link` against a real echo process, through the proxy
when it should fail; `teleop link-proxy` and `teleop bench link` options and output; `config check link`."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from teleop.rt import cli

ROOT = Path(__file__).resolve().parents[1]


def _start(args):
    """A `teleop` process that prints its bound address on stderr; (process, 'HOST:PORT')."""
    proc = subprocess.Popen([sys.executable, "-m", "teleop.rt.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    line = proc.stderr.readline()
    if "127.0.0.1:" not in line:
        proc.kill()
        proc.wait()
        pytest.fail(f"{args[0]} did not start: {line}{proc.stderr.read()}")
    return proc, "127.0.0.1:" + line.split("127.0.0.1:")[1].split(",")[0].split()[0]


def _stop(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=10)
    proc.stdout.close()
    proc.stderr.close()
    return out


@pytest.fixture
def echo_side():
    proc, address = _start(["diag", "link", "--serve", "127.0.0.1:0", "--json"])
    try:
        yield address
    finally:
        if proc.returncode is None:
            _stop(proc)


def test_diag_link_grades_a_clean_loopback_and_prints_one_json_object(echo_side, capsys):
    code = cli.main(["diag", "link", "--peer", echo_side, "--bind", "127.0.0.1:0", "--seconds", "1", "--json"])
    result = json.loads(capsys.readouterr().out)
    for key in ("success_rate", "lost", "rtt_p50_us", "rtt_p99_us", "rtt_max_us", "grade"):
        assert key in result
    # a shared machine may delay replies past their cycle (late, not lost); on loopback none is lost
    assert result["lost"] == 0 and result["cycles"] == 1000 and 0 < result["rtt_p50_us"] <= result["rtt_max_us"]
    assert result["grade"] in ("ok", "warning", "insufficient")
    assert code == (1 if result["grade"] == "insufficient" else 0)


def test_diag_link_through_a_lossy_proxy_is_insufficient_and_exits_1(echo_side, capsys):
    proxy, address = _start(["link-proxy", "--listen", "127.0.0.1:0", "--forward", echo_side, "--loss", "0.2",
                             "--seed", "3", "--json"])
    try:
        code = cli.main(["diag", "link", "--peer", address, "--bind", "127.0.0.1:0", "--seconds", "0.5", "--json"])
    finally:
        report = json.loads(_stop(proxy))
    result = json.loads(capsys.readouterr().out)
    assert code == 1 and result["grade"] == "insufficient" and result["success_rate"] < 0.9
    dropped = report["to_server"]["lost"] + report["to_client"]["lost"]
    assert result["lost"] == dropped  # each lost ping or reply is one unanswered cycle


def test_diag_link_with_a_key_refuses_a_key_file_others_can_read(tmp_path, capsys):
    key = tmp_path / "link.key"
    key.write_bytes(os.urandom(32))
    os.chmod(key, 0o644)
    assert cli.main(["diag", "link", "--peer", "127.0.0.1:9", "--key-file", str(key), "--seconds", "0.1"]) == 2
    assert "mode 0644" in capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["link-proxy", "--listen", "127.0.0.1", "--forward", "127.0.0.1:9"], "--listen = '127.0.0.1': expected HOST:PORT"),
    (["link-proxy", "--listen", "127.0.0.1:0", "--forward", "127.0.0.1:70000"], "port 70000: allowed 1-65535"),
    (["link-proxy", "--listen", "127.0.0.1:0", "--forward", "127.0.0.1:9", "--loss", "1.5"],
     "--loss = '1.5': allowed >= 0 and <= 1"),
    (["link-proxy", "--listen", "127.0.0.1:0", "--forward", "127.0.0.1:9", "--delay-ms", "-1"],
     "--delay-ms = '-1': allowed >= 0"),
    (["diag", "link", "--peer", "127.0.0.1:9", "--seconds", "0"], "--seconds = '0': allowed > 0"),
    (["diag", "link"], "one of the arguments --serve --peer is required"),
    (["bench", "link", "--seconds", "1"], "--seconds = '1': allowed >= 2"),
])
def test_bad_options_are_usage_errors_naming_option_value_and_range(args, message, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(args)
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_proxy_refuses_impairments_that_sum_above_one(capsys):
    code = cli.main(["link-proxy", "--listen", "127.0.0.1:0", "--forward", "127.0.0.1:9", "--loss", "0.6",
                     "--corrupt", "0.6", "--seconds", "0.1"])
    assert code == 2 and "allowed <= 1" in capsys.readouterr().err


def test_bench_link_reports_link_and_raw_round_trips(capsys):
    assert cli.main(["bench", "link", "--seconds", "2", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    for key in ("rtt_p50_us", "rtt_p99_us", "raw_udp_rtt_p50_us", "raw_udp_rtt_p99_us", "ratio_p50", "lost"):
        assert key in result
    assert result["cycles"] == 2000 and result["lost"] == 0
    assert result["ratio_p50"] == pytest.approx(result["rtt_p50_us"] / result["raw_udp_rtt_p50_us"], rel=1e-2)


def test_config_check_link_validates_addresses_and_key(tmp_path, capsys):
    assert cli.main(["config", "check", "link", str(ROOT / "config/link.toml"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["valid"] is True
    bad = tmp_path / "link.toml"
    bad.write_text((ROOT / "config/link.toml").read_text().replace('peer = "192.168.50.2:47111"',
                                                                     'peer = "192.168.50.2"'))
    assert cli.main(["config", "check", "link", str(bad)]) == 2
    assert "master.peer = '192.168.50.2': expected HOST:PORT" in capsys.readouterr().err
    # the loss policy is each side's: a bad one is refused in the side's config
    bad = tmp_path / "slave.toml"
    bad.write_text((ROOT / "config/slave.toml").read_text().replace("stop_after_ms = 20.0", "stop_after_ms = 5.0"))
    assert cli.main(["config", "check", "slave", str(bad)]) == 2
    assert "damping_after_ms = 10.0: allowed <= stop_after_ms" in capsys.readouterr().err
