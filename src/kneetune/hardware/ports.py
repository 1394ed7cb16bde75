"""Opening a real leg's devices: the ports first, the SDK's own output captured.

Without a leg, the SDK's ``DephyActuator`` (flexsea) looks up firmware
versions on the network, prints "unable to access S3 ..." on stdout (which
breaks ``--json``), creates ``~/.dephy`` and fails on a missing
``~/.dephy/available_versions.yaml``, never naming the port.  So
:func:`check_ports` looks at the device files before the SDK is touched (no
port, no SDK call, nothing created), and :func:`sdk_output_captured` holds
whatever the SDK writes on file descriptors 1 and 2 while devices are built
and started; an error names the port and quotes the SDK's first line.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from kneetune.hardware.config import LegConfig


class DeviceError(ValueError):
    """A device of the leg cannot be opened (one line naming its port)."""


def check_ports(cfg: LegConfig) -> None:
    """DeviceError naming the first missing device file of ``cfg`` (nothing is opened or created)."""
    wanted = (("actpack", cfg.actuator_port, "actuator_port"), ("joint encoder", cfg.encoder_bus, "encoder_bus"),
              ("load cell", f"/dev/i2c-{cfg.loadcell_bus}", "loadcell_bus"))
    for what, port, key in wanted:
        if not Path(port).exists():
            raise DeviceError(f"no {what} at {port} (leg.toml {key}): is the leg connected and switched on?")


@contextlib.contextmanager
def sdk_output_captured(port: str) -> Iterator[list[str]]:
    """Capture file descriptors 1 and 2 for the block; the captured lines in the yielded list.

    An exception in the block becomes a :class:`DeviceError` naming ``port`` and the SDK's
    first line of output."""
    lines: list[str] = []
    sys.stdout.flush()
    sys.stderr.flush()
    saved = (os.dup(1), os.dup(2))
    text = io.StringIO()  # Python-level writes, where sys.stdout is not file descriptor 1
    with tempfile.TemporaryFile(mode="w+b") as buf:
        os.dup2(buf.fileno(), 1)
        os.dup2(buf.fileno(), 2)
        error: BaseException | None = None
        try:
            with contextlib.redirect_stdout(text), contextlib.redirect_stderr(text):
                yield lines
        except Exception as exc:  # noqa: BLE001 - the SDK raises anything; reported in one line below
            error = exc
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
            buf.seek(0)
            said = buf.read().decode(errors="replace") + text.getvalue()
            lines.extend(ln.strip() for ln in said.splitlines() if ln.strip())
    if error is not None:
        said = f"; the SDK said: {lines[0]}" if lines else ""
        raise DeviceError(f"cannot open the leg's devices at {port}: {type(error).__name__}: {error}{said}") from None
