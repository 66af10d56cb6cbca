"""uamkit: sequential manipulation planning, control and simulation for over-actuated UAMs.

The package mirrors the data flow of the paper (Su, Li, Jiao et al., IROS 2023):

``models`` (platform parameters, kinematic trees, URDF/MuJoCo generation)
-> ``dynamics`` (eqs. 1-3) -> ``vkc`` (virtual kinematic chains) -> ``planning``
(trajectory optimization, eqs. 4-10) -> ``tasks`` (sequential scenarios).
``control`` and ``sim`` consume reference trajectories; ``viz`` reads results only.
"""

from uamkit.errors import (
    ModelError,
    ParameterError,
    PlanningError,
    ScenarioError,
    UamkitError,
)

__version__ = "0.1.0"

__all__ = [
    "ModelError",
    "ParameterError",
    "PlanningError",
    "ScenarioError",
    "UamkitError",
    "__version__",
]
