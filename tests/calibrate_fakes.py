"""A stand-in trial function for the results-file tests of ``knotplan.sim.calibrate``: the
bookkeeping (append, flush, resume) is exercised without physics; the slow CLI test runs the
real trial. Importable by spawned worker processes (``tests`` is on ``pythonpath``)."""

from __future__ import annotations


def fake_trial(trial) -> dict:
    """A record for ``trial``: success on even seeds, 2 simulated seconds."""
    ok = trial.seed % 2 == 0
    keys = {"class": trial.cls, "state": trial.state, "move": trial.move, "seed": trial.seed}
    keys.update({"rope": trial.rope} if trial.rope else {})
    return {**keys, "success": ok, "recognized": trial.expected if ok else "", "sim_seconds": 2.0}


def broken_trial(trial) -> dict:
    """A trial whose worker fails."""
    raise RuntimeError("physics server lost")
