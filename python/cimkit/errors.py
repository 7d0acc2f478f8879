"""The exceptions cimkit raises on purpose: one base class, one subclass per kind of problem."""

from cimkit._core import CimkitError, MapError, ModelError, QueryError

__all__ = ["CimkitError", "MapError", "ModelError", "QueryError"]
