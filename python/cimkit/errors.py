"""The exceptions cimkit raises on purpose: one base class, one subclass per kind of problem (the
core's `Error` variants; `cimkit.driver_model.ind.IndFormatError` for inD recordings)."""

from cimkit._core import (
    CimkitError,
    ConfigError,
    MapError,
    ModelError,
    PlanError,
    QueryError,
    ScenarioError,
)

__all__ = ["CimkitError", "ConfigError", "MapError", "ModelError", "PlanError", "QueryError", "ScenarioError"]
