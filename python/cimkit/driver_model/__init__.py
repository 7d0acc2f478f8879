"""The learned driver model of the optimization-based planner: MLP_acc (acceleration over the
next step, trained with PPO in closed loop) and MLP_gap (goes before a prioritized vehicle or
not, trained supervised on gap decisions). Inference runs in the Rust core; training needs
PyTorch (`pip install 'cimkit[train]'`).

- `nets`: the PyTorch networks and the model file (`cimkit-driver-model` v1) they export to;
- `gap_data`: gap decisions from trajectories (simulator runs or drone data);
- `ind`: a loader for the inD drone dataset's file format;
- `training`: `cimkit train driver-model`.
"""

from cimkit import _core
from cimkit._core import ACC_INPUTS, GAP_INPUTS

__all__ = ["ACC_INPUTS", "GAP_INPUTS", "builtin"]


def builtin() -> _core.DriverModel:
    """The model shipped in the package (embedded in the core)."""
    return _core.DriverModel.builtin()


def load(path: str) -> _core.DriverModel:
    from pathlib import Path

    return _core.DriverModel.from_json(Path(path).read_text(encoding="utf-8"))
