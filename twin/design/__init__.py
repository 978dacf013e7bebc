"""Design tools of Chapters 2-3: the global isotropy index with task-dependent
normalisation, the culling optimiser (Table 3.1), torque ellipses (§2.2.2), the workspace
envelope (§3.12) and a device datasheet.  See docs/design.md.

Modules: ``gii`` (GII, singular values, normalisation), ``grid`` (parameter spaces),
``planar`` (the five-bar's design matrix over designs x points), ``culling`` (culling and
exhaustive search), ``tight`` (``--bound tight``: box bounds, then culling), ``table31``
(the Table 3.1 study), ``master`` (the whole 6-DOF master as a design problem),
``ellipses`` (§2.2.2),
``workspace`` (§3.12), ``datasheet``, ``plots``, ``cli``.  The GII itself is
``twin.design.gii.gii`` (the name ``gii`` here is the module).
"""

from .culling import MatrixProblem, cull, exhaustive
from .gii import condition_number, gii_from_extremes, normalise, singular_values, sv_extremes
from .grid import ParameterGrid
from .planar import PlanarFiveBarProblem

__all__ = [
    "MatrixProblem",
    "ParameterGrid",
    "PlanarFiveBarProblem",
    "condition_number",
    "cull",
    "exhaustive",
    "gii_from_extremes",
    "normalise",
    "singular_values",
    "sv_extremes",
]
