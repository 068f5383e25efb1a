"""Writing point chains: the formats ``knotplan recognize`` reads (``recognize.load_points``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from knotplan.errors import KnotplanError
from knotplan.files import atomic_path


def save_points(points: np.ndarray, path: str | Path) -> Path:
    """Write an (N,3) chain as ``.csv`` (x,y,z header), ``.npy`` or ``.json`` by extension,
    atomically (:func:`knotplan.files.atomic_path`)."""
    p = Path(path)
    pts = np.asarray(points, dtype=float)
    suffix = p.suffix.lower()
    if suffix not in (".csv", ".npy", ".json"):
        raise KnotplanError(f"{p}: unknown point-chain format {suffix!r} (use .csv, .npy or .json)")
    with atomic_path(p) as tmp:
        if suffix == ".csv":
            rows = "\n".join(f"{x:.6f},{y:.6f},{z:.6f}" for x, y, z in pts)
            tmp.write_text("x,y,z\n" + rows + "\n", encoding="utf-8")
        elif suffix == ".npy":
            with open(tmp, "wb") as f:
                np.save(f, pts, allow_pickle=False)
        else:
            tmp.write_text(json.dumps({"points": pts.round(6).tolist()}), encoding="utf-8")
    return p
