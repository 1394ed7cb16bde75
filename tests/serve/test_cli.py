"""``kneetune serve`` as a command: its first line, the token, the --host warning, SIGKILL leaves nothing behind."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import require_extra

require_extra("fastapi", "serve")
require_extra("uvicorn", "serve")

FIRST_LINE = re.compile(r"^kneetune serve: http://(127\.0\.0\.1|0\.0\.0\.0):(\d+)/\?token=([0-9a-f]{48})$")


def start(tmp_path: Path, *args: str) -> tuple[subprocess.Popen[str], str, str]:
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parents[2] / "src"))
    proc = subprocess.Popen([sys.executable, "-m", "kneetune.cli.main", "serve", "--port", "0", "--runs-dir",
                             str(tmp_path / "runs"), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, start_new_session=True)
    assert proc.stdout is not None
    line = proc.stdout.readline().rstrip("\n")
    m = FIRST_LINE.match(line)
    assert m, line
    return proc, f"http://127.0.0.1:{m.group(2)}", m.group(3)


def get(url: str, token: str | None = None, data: Any = None) -> tuple[int, Any]:
    req = urllib.request.Request(url, data=None if data is None else json.dumps(data).encode(),
                                 headers={"Content-Type": "application/json", "X-Kneetune-Client": "cli-test",
                                          **({"Authorization": f"Bearer {token}"} if token else {})})
    deadline = time.monotonic() + 30
    while True:
        try:
            with urllib.request.urlopen(req, timeout=10) as r:
                return r.status, json.loads(r.read() or b"null")
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read() or b"null")
        except urllib.error.URLError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(d.name))
    out: set[int] = set()
    todo = [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.add(c)
            todo.append(c)
    return out


def alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def test_first_line_token_and_sigkill_with_a_session_running(tmp_path: Path) -> None:
    proc, base, token = start(tmp_path)
    try:
        assert get(base + "/api/health")[0] == 200
        assert get(base + "/api/sessions")[0] == 401
        assert get(base + "/api/sessions", "not-the-token")[0] == 401
        code, body = get(base + "/api/sessions", token, {"subject": "tutorial", "tuner": "newton",
                                                         "pace": "realtime", "speed": 2.0})
        assert code == 200, body
        sid = body["id"]
        deadline = time.monotonic() + 60
        while get(f"{base}/api/sessions/{sid}", token)[1]["cycles"] < 2:
            assert time.monotonic() < deadline
            time.sleep(0.2)
        kids = descendants(proc.pid)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    time.sleep(0.5)
    assert not alive(proc.pid)
    assert not [k for k in kids if alive(k)]
    assert (tmp_path / "runs" / "serve" / sid / "cycles.jsonl").stat().st_size > 0


def test_another_host_is_allowed_with_a_warning(tmp_path: Path) -> None:
    proc, base, token = start(tmp_path, "--host", "0.0.0.0")
    try:
        assert get(base + "/api/health")[0] == 200
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    assert proc.stderr is not None
    err = proc.stderr.read()
    assert "kneetune: warning: --host '0.0.0.0' makes the server reachable from the network" in err


@pytest.mark.parametrize("args, words", [
    (["--port", "70000"], "70000"),
    (["--host", ""], "--host ''"),
    (["--host", "no such host"], "cannot bind"),
])
def test_bad_options_are_one_line(tmp_path: Path, args: list[str], words: str) -> None:
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parents[2] / "src"))
    run = subprocess.run([sys.executable, "-m", "kneetune.cli.main", "serve", "--runs-dir", str(tmp_path / "r"),
                          *args], capture_output=True, text=True, env=env, timeout=60)
    assert run.returncode == 2 and run.stdout == ""
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("kneetune: error:") and words in lines[0], run.stderr
    assert not (tmp_path / "r").exists()
