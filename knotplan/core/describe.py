"""A state in every notation at once, as one JSON-ready record (what ``knotplan show`` prints)."""

from __future__ import annotations

from knotplan.core.canonical import canonical, canonical_code
from knotplan.core.diagram import Diagram
from knotplan.core.notation import pdata_rows, pdata_text


def describe(d: Diagram, ends: str = "oriented") -> dict:
    """Code, P-data, Face List, signs, Gauss word, writhe and endpoint faces of ``d``."""
    d = canonical(d, d.surface, ends)
    faces = d.faces

    def end(e: str) -> dict:
        i = d.endpoint_face(e)
        return {"face": f"F{i + 1}", "outer": d.endpoint_in_outer(e)}

    return {
        "code": canonical_code(d, d.surface, ends),
        "crossings": d.n,
        "pdata": pdata_rows(d),
        "pdata_text": pdata_text(d),
        "face_list": d.face_list_text(),
        "faces": [f.text() for f in faces],
        "surface": d.surface,
        "ends": ends,
        "signs": ["+" if s > 0 else "-" for s in d.signs],
        "gauss_word": d.gauss_word(),
        "writhe": d.writhe,
        "endpoints": {"I": end("I"), "T": end("T")},
    }
