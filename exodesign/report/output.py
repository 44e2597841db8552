"""What a result records of the software that made it."""
from __future__ import annotations

import platform
import sys
from importlib import metadata


def package_versions(names=("exodesign", "numpy", "scipy", "pandas", "numba", "matplotlib", "optuna",
                            "cvxpy", "pydantic", "pyarrow")) -> dict:
    """Installed versions of the packages a result depends on."""
    out: dict[str, str | None] = {"python": sys.version.split()[0], "platform": platform.platform()}
    for n in names:
        try:
            out[n] = metadata.version(n)
        except metadata.PackageNotFoundError:
            out[n] = None
    return out


