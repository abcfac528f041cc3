"""Ceilings and floors of the robot experiment: what needs no forward model.

The floors (``nothing``, ``random``, ``target_joints``) and the oracle that searches the
simulator itself are planners of the one registry (`cablerepro.optimisers.get_planner`); they
live in `cablerepro.optimisers.references`, whose docstring describes them.  This module keeps
their names where the evaluation and the book look them up.
"""

from __future__ import annotations

from .optimisers.model_ops import NO_CABLE_COST, target_cost
from .optimisers.references import (
    CEILING_METHODS,
    FLOOR_METHODS,
    REFERENCE_METHODS,
    OraclePlanner,
    best_so_far,
    oracle_search,
)

__all__ = ["CEILING_METHODS", "FLOOR_METHODS", "NO_CABLE_COST", "REFERENCE_METHODS",
           "OraclePlanner", "best_so_far", "oracle_search", "target_cost"]
