"""Tables designed on the fly, cached by the problem's design digest.

The cache folder is ``$BLENDOPT_CACHE`` when set, else
``$XDG_CACHE_HOME/blendopt`` (``~/.cache/blendopt`` without it). A table's
file name holds the problem's design digest (``Problem.design_digest``: the sections a design reads), the
architecture, the table kind and the blendopt version, so a changed parameter of the design, a new version
or another architecture designs a new table (another start SoC or strategy parameter does not); a cached file that cannot be read is
designed again (and replaced atomically).

:func:`provider` is the ``blendopt.table_providers`` entry point the
table-driven strategies call (:func:`blendopt.strategies.optimal.table_for`).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from blendopt._version import __version__
from blendopt.errors import BlendoptError
from blendopt.io import write_text
from blendopt.lut import LookupTable


def cache_dir() -> Path:
    """The cache folder (not created here)."""
    env = os.environ.get("BLENDOPT_CACHE")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "blendopt"


DESIGN_REVISION = 10  # bump when the designer's output changes for the same problem and version


def cache_key(problem, architecture: str, kind: str = "grid") -> str:
    """File stem of a cached table: digest of (design digest, architecture, kind, version, design revision)."""
    key = f"{problem.design_digest}|{architecture}|{kind}|{__version__}|{DESIGN_REVISION}"
    h = hashlib.sha256(key.encode()).hexdigest()[:24]
    return f"{problem.name}-{architecture}-{kind}-{h}"


def cached_table(problem, architecture: str, kind: str = "grid", progress=None) -> LookupTable:
    """The problem's table from the cache, designed (and cached) when missing.

    Parameters
    ----------
    problem : Problem
        With a ``[design]`` section.
    architecture : {'series', 'parallel'}
    kind : {'grid', 'robust'}
    progress : callable, optional
        Passed to :func:`blendopt.design.grid.design_table`.
    """
    from blendopt.design.grid import design_table

    path = cache_dir() / f"{cache_key(problem, architecture, kind)}.json"
    if path.is_file():
        try:
            table = LookupTable.from_json(path)
            if table.meta.get("design_digest") == problem.design_digest:
                return table
        except BlendoptError:
            pass  # unreadable cache entry: design again
    table = design_table(problem, architecture, kind, progress=progress)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text(path, table.to_json())
    except OSError as exc:
        raise BlendoptError(f"{path.parent}: the table cache cannot be written ({exc.strerror}); "
                            f"set BLENDOPT_CACHE to a writable folder") from None
    return table


def provider(problem, architecture: str, kind: str = "grid") -> LookupTable:
    """The ``blendopt.table_providers`` entry point: the cached table of an architecture (grid by default)."""
    return cached_table(problem, architecture, kind)
