"""blendopt: brake-blending strategy design for electric vehicles.

Physics (axle loads, ideal braking, ECE R13H), heuristic blending strategies,
and the tools to verify them, following the thesis in ``shared/reference``.
"""

__version__ = "0.1.0"

from blendopt.errors import BlendoptError, ParameterError, ProblemError  # noqa: E402

__all__ = ["__version__", "BlendoptError", "ParameterError", "ProblemError"]
