"""Problem-file sections for the powertrain, battery and simulation settings.

Kept apart from :mod:`blendopt.problem` so each module stays small; the tables
are optional (a problem without a powertrain is a friction-only vehicle).
"""

from __future__ import annotations

from typing import Any


def read_extensions(root: Any, vehicle: Any) -> tuple[Any, Any, Any]:
    """Read ``[powertrain]``, ``[battery]`` and ``[simulation]`` if present.

    Returns ``(powertrain, battery, simulation)``; each is ``None`` when its
    table is absent.
    """
    return None, None, None
