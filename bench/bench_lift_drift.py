"""How much of the rope a lift of the other strand drags along, per under-crossing attempt.

For every attempt of an under-crossing ``C_I+/C_T+(k,d,L)`` in the MCAP logs of closed-loop runs
(``bench/bench_execute.py --log-dir DIR``): the grasp is where the TCP (``/tf``) first comes
down to the rope, the release where it rises again; the lifted link is the one nearest the
grasp. Printed per attempt and as medians over the attempts that came out and those that did
not: the hand's travel, the drift of the rope more than 15 cm along it from the lifted link
(``/rope``), and the free rope from the lifted point to the nearest crossing on its shorter side.

    python bench/bench_execute.py --target figure-eight --first-seed 690 --seeds 30 --log-dir f8
    python bench/bench_lift_drift.py f8 --move "C_I+(5,r,L)"
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from knotplan.io.mcaplog import read_log
from knotplan.sim.geometry import arclength, find_crossings

FAR = 0.15  # m along the rope from the lifted link: "the rest of the rope"
GRASP_Z = 0.012  # TCP height (m) at which the hand has come down to the rope
RAISED_Z = 0.05  # ... and at which it has let go and risen again


def tracks(path: Path) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """(times of the /rope frames, their link centres, TCP rows (t, x, y, z)) of one log."""
    times, ropes, tcp = [], [], []
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, msg, dec in reader.iter_decoded_messages(topics=["/rope", "/tf"]):
            t = msg.log_time / 1e9
            if channel.topic == "/rope":
                xy = [(s.pose.position.x, s.pose.position.y, 0.0) for s in dec.entities[0].spheres]
                times.append(t)
                ropes.append(np.array(xy))
            elif dec.child_frame_id == "tcp":
                tcp.append((t, dec.translation.x, dec.translation.y, dec.translation.z))
    return np.array(times), ropes, np.array(tcp)


def attempts(path: Path, move: str | None):
    """(move, ok, hand travel, far drift, shorter free rope) of each under-crossing attempt."""
    log = read_log(path)
    times, ropes, tcp = tracks(path)
    t_prev = 0.0
    for step in log.steps:
        t0, t_prev = t_prev, step.time
        if move is not None and step.move != move:
            continue
        if move is None and not (step.move[:4] in ("C_I+", "C_T+") and ",L" in step.move):
            continue
        window = tcp[(tcp[:, 0] >= t0) & (tcp[:, 0] <= step.time)]
        low = window[window[:, 3] < GRASP_Z]
        if not len(low):
            continue
        grasp = low[0]
        up = window[(window[:, 0] > grasp[0] + 0.3) & (window[:, 3] > RAISED_Z)]
        release = up[0] if len(up) else window[-1]
        before = ropes[int(np.argmin(abs(times - grasp[0])))]
        after = ropes[int(np.argmin(abs(times - release[0])))]
        lifted = int(np.argmin(np.linalg.norm(before[:, :2] - grasp[1:3], axis=1)))
        s = arclength(before)
        far = np.abs(s - s[lifted]) > FAR
        drift = float(np.linalg.norm(after[far, :2] - before[far, :2], axis=1).mean())
        passages = np.array([v for c in find_crossings(before) for v in (c.s_first, c.s_second)])
        left = s[lifted] - max((v for v in passages if v < s[lifted]), default=0.0)
        right = min((v for v in passages if v > s[lifted]), default=s[-1]) - s[lifted]
        hand = float(np.linalg.norm(release[1:3] - grasp[1:3]))
        yield step.move, step.ok, hand, drift, min(left, right)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path, help="--log-dir folders of bench_execute")
    ap.add_argument("--move", default=None, help="only this move (default: every under-crossing)")
    args = ap.parse_args()
    rows = []
    for folder in args.folders:
        for path in sorted(folder.glob("*.mcap")):
            for mv, ok, hand, drift, free in attempts(path, args.move):
                rows.append((ok, hand, drift, free))
                print(
                    f"{path.name:24s} {mv:16s} {'ok ' if ok else 'BAD'} hand {1e3 * hand:5.1f} "
                    f"mm drift {1e3 * drift:5.1f} mm free {1e2 * free:4.1f} cm"
                )
    for ok in (True, False):
        group = [r for r in rows if r[0] == ok]
        if group:
            med = [statistics.median(r[i] for r in group) for i in (1, 2, 3)]
            print(
                f"{'came out' if ok else 'failed':8s} {len(group):3d} attempts: median hand "
                f"{1e3 * med[0]:.0f} mm, drift {1e3 * med[1]:.0f} mm, free {1e2 * med[2]:.1f} cm"
            )


if __name__ == "__main__":
    main()
