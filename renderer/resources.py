"""Where shaders and shipped profiles are found at run time.

A wheel carries ``shaders/`` and ``configs/`` inside the ``renderer`` package
(see ``pyproject.toml``); a checkout or an editable install has them at the
top of the repository, beside ``renderer/``. Both layouts are tried, in that
order, so the same code runs installed and from the checkout.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


@cache
def _find(name: str) -> Path:
    for candidate in (_PACKAGE / name, _PACKAGE.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(
        f"lentimux installation is incomplete: no {name}/ directory beside {_PACKAGE}"
    )


def shaders_dir() -> Path:
    return _find("shaders")


def configs_dir() -> Path:
    return _find("configs")
