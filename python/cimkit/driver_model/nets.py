"""The driver model's networks in PyTorch, and their model file.

Both MLPs have two hidden layers of 16 with ReLU (the paper's size) after a fixed input
normalisation; the core evaluates the exported file with the same arithmetic (tested).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from cimkit._core import ACCEL_RANGE
from cimkit.driver_model import ACC_INPUTS, GAP_INPUTS
from cimkit.errors import CimkitError

HIDDEN = 16
"""[m/s^2] the acceleration MLP_acc's output is clipped to (the training environment's range)."""

# Input normalisation ((x - offset) / scale): typical magnitudes of each input.
ACC_SCALE = {"d_stop": 50.0, "v": 10.0, "v_max": 10.0, "d_lead": 50.0, "v_lead": 10.0}
GAP_SCALE = {"d_target": 30.0, "v": 10.0, "v_other": 10.0, "d_stop_other": 50.0}
HEADING_SCALE = 0.5


def _torch() -> Any:
    try:
        import torch
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise CimkitError("training needs PyTorch: pip install 'cimkit[train]'") from e
    return torch


def scales(inputs: list[str]) -> list[float]:
    table = {**ACC_SCALE, **GAP_SCALE} if inputs == GAP_INPUTS else ACC_SCALE
    return [table.get(name, HEADING_SCALE) for name in inputs]


def make_mlp(inputs: list[str]) -> Any:
    """Normalisation, then Linear-ReLU-Linear-ReLU-Linear to one output."""
    torch = _torch()
    nn = torch.nn

    class Mlp(nn.Module):  # type: ignore[misc, name-defined]
        def __init__(self) -> None:
            super().__init__()
            self.inputs = list(inputs)
            self.register_buffer("offset", torch.zeros(len(inputs)))
            self.register_buffer("scale", torch.tensor(scales(self.inputs)))
            self.net = nn.Sequential(
                nn.Linear(len(inputs), HIDDEN),
                nn.ReLU(),
                nn.Linear(HIDDEN, HIDDEN),
                nn.ReLU(),
                nn.Linear(HIDDEN, 1),
            )

        def forward(self, x: Any) -> Any:
            return self.net((x - self.offset) / self.scale).squeeze(-1)

    return Mlp()


def export_mlp(mlp: Any) -> dict[str, Any]:
    layers = [m for m in mlp.net if hasattr(m, "weight")]
    return {
        "inputs": mlp.inputs,
        "offset": mlp.offset.tolist(),
        "scale": mlp.scale.tolist(),
        "layers": [{"weight": m.weight.detach().tolist(), "bias": m.bias.detach().tolist()} for m in layers],
    }


def load_mlp(spec: dict[str, Any]) -> Any:
    torch = _torch()
    mlp = make_mlp(spec["inputs"])
    layers = [m for m in mlp.net if hasattr(m, "weight")]
    with torch.no_grad():
        mlp.offset.copy_(torch.tensor(spec["offset"]))
        mlp.scale.copy_(torch.tensor(spec["scale"]))
        for m, layer in zip(layers, spec["layers"], strict=True):
            m.weight.copy_(torch.tensor(layer["weight"]))
            m.bias.copy_(torch.tensor(layer["bias"]))
    return mlp


def model_json(acc: Any, gap: Any, training: dict[str, Any]) -> str:
    return json.dumps(
        {
            "format": "cimkit-driver-model",
            "version": 1,
            "accel_range": list(ACCEL_RANGE),
            "acc": export_mlp(acc),
            "gap": export_mlp(gap),
            "training": training,
        },
        indent=1,
    )


def read_model(path: str | Path) -> tuple[Any, Any, dict[str, Any]]:
    """The two networks of a model file, as PyTorch modules, and its training notes."""
    spec = json.loads(Path(path).read_text(encoding="utf-8"))
    return load_mlp(spec["acc"]), load_mlp(spec["gap"]), spec.get("training", {})


__all__ = ["ACCEL_RANGE", "ACC_INPUTS", "GAP_INPUTS", "export_mlp", "load_mlp", "make_mlp", "model_json"]
