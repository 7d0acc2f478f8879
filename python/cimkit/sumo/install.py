"""Finding SUMO: the `eclipse-sumo` wheel of the `sumo` extra (or a SUMO_HOME), and libsumo."""

from __future__ import annotations

import functools
import os
import shutil
from pathlib import Path
from typing import Any

from cimkit.errors import CimkitError

MISSING = "SUMO is not installed: pip install 'cimkit[sumo]' (eclipse-sumo and libsumo 1.28)"


@functools.cache
def sumo_home() -> Path:
    try:
        import sumo

        return Path(sumo.SUMO_HOME)
    except ImportError:
        pass
    if os.environ.get("SUMO_HOME"):
        return Path(os.environ["SUMO_HOME"])
    raise CimkitError(MISSING)


def sumo_binary(name: str) -> str:
    """The path of a SUMO tool (`netconvert`, `sumo`)."""
    found = shutil.which(name, path=str(sumo_home() / "bin"))
    if found is None:
        raise CimkitError(f"{MISSING}; no {name} in {sumo_home() / 'bin'}")
    return found


def libsumo() -> Any:
    """SUMO in this process (one simulation at a time per process)."""
    os.environ.setdefault("SUMO_HOME", str(sumo_home()))
    try:
        import libsumo as ls
    except ImportError as e:
        raise CimkitError(MISSING) from e
    return ls
