"""cimkit: cooperative intersection management for mixed traffic (Klimke, Mertens et al.)."""

from cimkit._core import __version__
from cimkit.errors import CimkitError, MapError, QueryError
from cimkit.map import DEFAULT_MAP, Map

__all__ = ["DEFAULT_MAP", "CimkitError", "Map", "MapError", "QueryError", "__version__"]
