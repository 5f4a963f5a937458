"""Running the real ``lentimux`` command in a child process, for the tests.

``python -m server.cli`` from the checkout: the same entry point as the
installed ``lentimux`` script, and it needs no install to run.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def ctrl_c_delivered() -> None:
    """``preexec_fn`` for a child the test stops with SIGINT, as Ctrl-C would: a suite
    started in the background (`make test &`) has SIGINT ignored, and a child would
    inherit that and never see the signal."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def child_env(**extra: str) -> dict[str, str]:
    """The environment for a ``python -m server.cli`` child: the checkout first on its
    path, then whatever path this process was given (a GPU host's carried packages)."""
    path = os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))
    return {**os.environ, "PYTHONPATH": path, **extra}


def lentimux(
    *args: object,
    timeout: float = 120,
    env: dict[str, str] | None = None,
    cwd: Path = REPO,
) -> subprocess.CompletedProcess[str]:
    """Run ``lentimux ARGS...`` (in ``cwd``) to the end; output captured as text."""
    return subprocess.run(
        [sys.executable, "-m", "server.cli", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=child_env(**(env or {})),
    )
