"""``kneetune serve``: the clinic's screen, a live tuning session in the browser (parsing only; docs/clinic.md)."""

from __future__ import annotations

import secrets
import sys
from pathlib import Path
from typing import Annotated

import typer

from kneetune.cli.common import fail, output_dir

LOCALHOST = ("127.0.0.1", "localhost", "::1")


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    app.command("serve")(serve)
    bench_app.command("serve-latency")(bench_serve_latency)
    bench_app.command("serve-soak")(bench_serve_soak)
    bench_app.command("serve-leg")(bench_serve_leg)


OUT_HELP = "Benchmarks file to update (its other sections are kept)."


def _browser_ready() -> None:
    from kneetune.extras import require
    from kneetune.serve.browser import chromium_missing

    for module in ("fastapi", "uvicorn", "selenium"):
        try:
            require(module, extra="serve", needed_for="the serve benchmarks")
        except ValueError as exc:
            fail(str(exc))
    why = chromium_missing()
    if why:
        fail(why)


def bench_serve_latency(
    out: Annotated[Path, typer.Option(help=OUT_HELP)] = Path("BENCHMARKS.md"),
    seconds: Annotated[float, typer.Option(min=5.0, max=3600.0, help="seconds of real-time walking measured")] = 60.0,
) -> None:
    """End of a cycle in the plant -> drawn in the browser, at real-time pace (BENCHMARKS.md 'serve-latency')."""
    from kneetune.cli.common import output_file, print_json, user_errors

    output_file(out, "--out", readable=True)
    _browser_ready()
    from kneetune.serve.bench import run_latency

    with user_errors():
        res = run_latency(out, seconds=seconds, command=f"kneetune bench serve-latency --seconds {seconds:g}")
    print_json(res)


def bench_serve_soak(
    out: Annotated[Path, typer.Option(help=OUT_HELP)] = Path("BENCHMARKS.md"),
    minutes: Annotated[float, typer.Option(min=0.5, max=600.0, help="minutes of walking")] = 10.0,
    speed: Annotated[float, typer.Option(min=1.0, max=100.0, help="times real time")] = 20.0,
    observers: Annotated[int, typer.Option(min=0, max=8, help="observer pages (chromium)")] = 2,
) -> None:
    """A session with observers at 20 x real time: nothing missing, server memory growth (BENCHMARKS.md
    'serve-soak')."""
    from kneetune.cli.common import output_file, print_json, user_errors

    output_file(out, "--out", readable=True)
    _browser_ready()
    from kneetune.serve.bench import run_soak

    with user_errors():
        res = run_soak(out, minutes=minutes, speed=speed, observers=observers,
                       command=f"kneetune bench serve-soak --minutes {minutes:g} --speed {speed:g} "
                               f"--observers {observers}")
    print_json(res)


def bench_serve_leg(
    out: Annotated[Path, typer.Option(help=OUT_HELP)] = Path("BENCHMARKS.md"),
    seconds: Annotated[float, typer.Option(min=5.0, max=3600.0, help="seconds of the paced leg per row")] = 60.0,
) -> None:
    """A virtual-leg session from the page, two browsers watching, beside bench leg's row (BENCHMARKS.md
    'serve-leg'; needs the osl extra: .venv-osl)."""
    from kneetune.cli.common import output_file, print_json, user_errors
    from kneetune.hardware.sdk import SdkMissing, require_sdk

    output_file(out, "--out", readable=True)
    _browser_ready()
    try:
        require_sdk()
    except SdkMissing as exc:
        fail(str(exc))
    from kneetune.serve.bench import run_leg

    with user_errors():
        res = run_leg(out, seconds=seconds, command=f"kneetune bench serve-leg --seconds {seconds:g}")
    print_json(res)


def serve(
    host: Annotated[str, typer.Option(help="Address to bind; anything but localhost is reachable from the network "
                                           "(allowed, with a warning)")] = "127.0.0.1",
    port: Annotated[int, typer.Option(min=0, max=65535, help="TCP port (0: a free one)")] = 8765,
    runs_dir: Annotated[Path, typer.Option("--runs-dir", help="Where sessions are written (RUNS_DIR/serve/<id>/) "
                                                              "and legs are found (RUNS_DIR/legs/<name>/)")]
    = Path("runs"),
) -> None:
    """Serve the clinic's page and its API: start, watch and steer tuning sessions from a browser."""
    from kneetune.extras import require

    for module in ("fastapi", "uvicorn"):
        try:
            require(module, extra="serve", needed_for="kneetune serve")
        except ValueError as exc:
            fail(str(exc))
    if not host.strip() or host != host.strip():
        fail(f"--host {host!r} must be an address or a host name to bind (default 127.0.0.1)")
    output_dir(runs_dir / "serve", "--runs-dir")
    import socket

    import uvicorn

    from kneetune.serve.app import create_app

    token = secrets.token_hex(24)
    sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        fail(f"--host {host!r} --port {port}: cannot bind ({exc.strerror or exc})")
    bound = sock.getsockname()[1]
    shown = f"[{host}]" if ":" in host else host
    print(f"kneetune serve: http://{shown}:{bound}/?token={token}", flush=True)
    if host not in LOCALHOST:
        print(f"kneetune: warning: --host {host!r} makes the server reachable from the network; anyone with the "
              "token can control a session (the connection is not encrypted)", file=sys.stderr, flush=True)
    app = create_app(runs_dir.resolve(), token)
    config = uvicorn.Config(app, log_level="warning", ws="websockets-sansio", lifespan="on", access_log=False)
    server = uvicorn.Server(config)
    server.run(sockets=[sock])
