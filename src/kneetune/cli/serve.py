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
