"""Writing point chains: the formats ``knotplan recognize`` reads (``recognize.load_points``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from knotplan.errors import KnotplanError


def save_points(points: np.ndarray, path: str | Path) -> Path:
    """Write an (N,3) chain as ``.csv`` (x,y,z header), ``.npy`` or ``.json`` by extension."""
    p = Path(path)
    pts = np.asarray(points, dtype=float)
    suffix = p.suffix.lower()
    if suffix == ".csv":
        rows = "\n".join(f"{x:.6f},{y:.6f},{z:.6f}" for x, y, z in pts)
        p.write_text("x,y,z\n" + rows + "\n", encoding="utf-8")
    elif suffix == ".npy":
        np.save(p, pts, allow_pickle=False)
    elif suffix == ".json":
        p.write_text(json.dumps({"points": pts.round(6).tolist()}), encoding="utf-8")
    else:
        raise KnotplanError(f"{p}: unknown point-chain format {suffix!r} (use .csv, .npy or .json)")
    return p
