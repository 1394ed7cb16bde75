"""Debian's chromium driven by selenium, and a ``kneetune serve`` process: what the browser test and the serve
benchmarks (:mod:`kneetune.serve.bench`) drive.  selenium is imported only when a browser is started."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
#: what chromium needs on a headless machine without a GPU or network
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage", "--window-size=1500,1250")
FIRST_LINE = re.compile(r"^kneetune serve: (http://[^/]+)/\?token=([0-9a-f]+)$")


def chromium_missing() -> str | None:
    for path in (CHROMIUM, CHROMEDRIVER):
        if shutil.which(path) is None:
            return f"{path} is missing (make chromium installs Debian's chromium and chromium-driver)"
    return None


class Served:
    """A ``kneetune serve`` subprocess on a free port; killed with SIGKILL by :meth:`kill`."""

    def __init__(self, runs_dir: Path, src: Path | None = None, python: str | None = None) -> None:
        env = dict(os.environ)
        if src is not None:
            env["PYTHONPATH"] = str(src)
        self.proc = subprocess.Popen([python or sys.executable, "-m", "kneetune.cli.main", "serve", "--port", "0",
                                      "--runs-dir", str(runs_dir)], stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, text=True, env=env, start_new_session=True)
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline().strip()
        m = FIRST_LINE.match(line)
        if not m:
            self.kill()
            raise RuntimeError(f"kneetune serve printed {line!r}")
        self.base, self.token = m.group(1), m.group(2)
        self.runs_dir = runs_dir

    def url(self, **query: str) -> str:
        return f"{self.base}/?token={self.token}" + "".join(f"&{k}={v}" for k, v in query.items())

    def rss_mb(self) -> float:
        for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
        return float("nan")

    def kill(self) -> None:
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait(10)


def browser(download_dir: Path | None = None) -> Any:
    """A fresh chromium (its own profile: its own browser context)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    for flag in FLAGS:
        opts.add_argument(flag)
    opts.add_argument("--user-data-dir=" + tempfile.mkdtemp(prefix="kneetune-chromium-"))
    opts.binary_location = CHROMIUM
    if download_dir is not None:
        opts.add_experimental_option("prefs", {"download.default_directory": str(download_dir),
                                               "download.prompt_for_download": False})
    return webdriver.Chrome(options=opts, service=Service(CHROMEDRIVER))


def wait(cond: Callable[[], Any], timeout: float = 60.0, what: str = "") -> Any:
    end = time.monotonic() + timeout
    while True:
        got = cond()
        if got:
            return got
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what or cond}")
        time.sleep(0.1)


def kt(driver: Any, expr: str) -> Any:
    """A value of the page's ``window.kt`` (what the page received and drew)."""
    return driver.execute_script(f"return {expr};")


def api(driver: Any, method: str, path: str, body: Any = None) -> dict[str, Any]:
    """Call the API from the page, as its client: ``{status, body}``."""
    script = """
const [method, path, body, done] = arguments;
fetch(path, {method, headers: {"Authorization": "Bearer " + window.KT_TOKEN, "X-Kneetune-Client": window.kt.client,
  "Content-Type": "application/json"}, body: body === null ? undefined : JSON.stringify(body)})
  .then(async r => done({status: r.status, body: await r.json().catch(() => null)}));
"""
    out: dict[str, Any] = driver.execute_async_script(script, method, path, body)
    return out


def start_session(driver: Any, *, plant: str = "simulator", tuner: str = "newton", pace: str = "realtime",
                  speed: float = 1.0, max_cycles: int = 400, window: int = 100, required: int = 100) -> None:
    """Fill the page's form (the adult, the nominal target) and press Start."""
    from selenium.webdriver.support.ui import Select

    Select(driver.find_element("id", "plant")).select_by_value(plant)
    Select(driver.find_element("id", "tuner")).select_by_value(tuner)
    Select(driver.find_element("id", "pace")).select_by_value(pace)
    for field, value in (("speed", speed), ("max-cycles", max_cycles), ("win", window), ("req", required)):
        el = driver.find_element("id", field)
        el.clear()
        el.send_keys(str(value))
    driver.find_element("id", "start").click()
