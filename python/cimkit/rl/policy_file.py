"""The trained policy's file: `cimkit-rl-policy` v1, safetensors (a JSON header, then the raw
little-endian tensors) whose metadata names the format, the architecture, its sizes, the input
features, the acceleration range and, where the actor has one, its speed governor's tau
(`speed_governor`, seconds). The core reads it (`_core.RlPolicy`, checked on load);
PyTorch is needed only to train, not to plan. Written with numpy alone, so that a file can be
made from any trainer's weights."""

from __future__ import annotations

import json
import struct
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import numpy.typing as npt

from cimkit import _core
from cimkit._core import ACCEL_RANGE, EDGE_FEATURES, NODE_FEATURES

FORMAT = "cimkit-rl-policy"
VERSION = "1"
ARCHITECTURE = "encoders+rgcn+gat+rgcn"


def metadata(
    hidden: int, edge_hidden: int, heads: int, speed_governor: float | None = None
) -> dict[str, str]:
    """The file's metadata for the network of `cimkit.rl.nets` with these sizes."""
    governor = {} if speed_governor is None else {"speed_governor": repr(float(speed_governor))}
    return {
        **governor,
        "format": FORMAT,
        "version": VERSION,
        "architecture": ARCHITECTURE,
        "hidden": str(hidden),
        "edge_hidden": str(edge_hidden),
        "heads": str(heads),
        "accel_min": repr(float(ACCEL_RANGE[0])),
        "accel_max": repr(float(ACCEL_RANGE[1])),
        "node_features": json.dumps(list(NODE_FEATURES)),
        "edge_features": json.dumps(list(EDGE_FEATURES)),
    }


def write_safetensors(
    path: str | Path, tensors: Mapping[str, npt.ArrayLike], meta: Mapping[str, str]
) -> Path:
    """Writes float32 tensors and string metadata in the safetensors layout."""
    arrays = {k: np.ascontiguousarray(v, dtype="<f4") for k, v in sorted(tensors.items())}
    header: dict[str, object] = {"__metadata__": dict(meta)}
    offset = 0
    for name, a in arrays.items():
        header[name] = {"dtype": "F32", "shape": list(a.shape), "data_offsets": [offset, offset + a.nbytes]}
        offset += a.nbytes
    raw = json.dumps(header, separators=(",", ":")).encode()
    raw += b" " * (-len(raw) % 8)  # the data starts 8-byte aligned
    p = Path(path)
    with p.open("wb") as f:
        f.write(struct.pack("<Q", len(raw)))
        f.write(raw)
        for a in arrays.values():
            f.write(a.tobytes())
    return p


def write_policy(
    path: str | Path, actor_state: Mapping[str, object], speed_governor: float | None = None
) -> Path:
    """The actor of `cimkit.rl.nets.make_networks` (its `state_dict()`, and its
    `speed_governor`) as a policy file."""
    from cimkit.rl.nets import EDGE_HIDDEN, HEADS, HIDDEN

    tensors = {
        k: np.asarray(v.detach().cpu().numpy() if hasattr(v, "detach") else v) for k, v in actor_state.items()
    }
    return write_safetensors(path, tensors, metadata(HIDDEN, EDGE_HIDDEN, HEADS, speed_governor))


def shipped(path: str | Path) -> Path:
    """Writes the policy shipped in the core to `path` (to fine-tune or inspect it)."""
    p = Path(path)
    p.write_bytes(_core.RlPolicy.builtin_file())
    return p


def read_safetensors(path: str | Path) -> tuple[dict[str, npt.NDArray[np.float32]], dict[str, str]]:
    """The float32 tensors and the metadata of a safetensors file."""
    raw = Path(path).read_bytes()
    (size,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8 : 8 + size])
    meta = header.pop("__metadata__", {})
    data = raw[8 + size :]
    tensors = {}
    for name, t in header.items():
        a, b = t["data_offsets"]
        tensors[name] = np.frombuffer(data[a:b], dtype="<f4").reshape(t["shape"]).copy()
    return tensors, meta


def load_actor(path: str | Path) -> object:
    """The PyTorch actor of `cimkit.rl.nets` with a policy file's weights (to fine-tune or
    compare; planning runs the file in the core)."""
    import torch

    from cimkit.rl.nets import make_networks

    tensors, meta = read_safetensors(path)
    governor = meta.get("speed_governor")
    actor = make_networks()[0](None if governor is None else float(governor))
    actor.load_state_dict({k: torch.from_numpy(v) for k, v in tensors.items()})
    actor.eval()
    return actor
