"""Depth recognition of rendered embedded states: recognised / refused / wrong, and the time.

Every plane state through 3 crossings (``levels(3)``: 1 + 8 + 120 + 2,112 states) and 50 random 4-
and 50 random 5-crossing states (seeded walks of ``C_I+`` moves from the straight string) are laid
out by ``embed`` (default rope layout, scaled by ``--scale`` in the table plane), turned by a seeded
angle, rendered as a 6 mm tube by the simulated D415-like depth camera 0.75 m above the table with
``--noise-mm`` noise at the table (plus 1 % random and 30 % edge dropout) and recognised without
a hint: "recognised" means the state or its reversal (one image cannot tell I from T).

Seeds: the tuning range uses seeds ``k`` (state k), the held-out range ``100000 + k``; tune only on
the first. Prints counts with 95 % Wilson intervals, the refusal reasons, and the median / p90 time
of ``recognize_depth`` on the 640x480 frames (``--time-frames`` of them, repeated 5 times each).

    python bench/bench_depth.py --range tune
    python bench/bench_depth.py --range held
    python bench/bench_depth.py --range tune --settled 100   # settled simulated ropes

A range runs in chunks of 200 states, each in a fresh process (pybullet never frees a mesh).
"""

from __future__ import annotations

import argparse
import collections
import math
import multiprocessing
import random
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from depth_scenes import Scene, camera_for_noise, capture, placed_chain  # noqa: E402
from geom_states import levels  # noqa: E402

from knotplan.core.canonical import canonical_code  # noqa: E402
from knotplan.core.diagram import Diagram  # noqa: E402
from knotplan.core.moves import legal_steps  # noqa: E402
from knotplan.geometry.depth import recognize_depth  # noqa: E402
from knotplan.geometry.embed import EmbedError  # noqa: E402
from knotplan.geometry.recognize import RecognitionError  # noqa: E402
from knotplan.sim.calibrate import wilson  # noqa: E402

OFFSET = {"tune": 0, "held": 100_000}
CHUNK = 200  # states per worker process (pybullet never frees a mesh: ~8 MB a state)


def random_state(n: int, rng: random.Random) -> Diagram:
    """A seeded walk of ``n`` ``C_I+`` moves from the straight string."""
    d = Diagram.straight()
    for _ in range(n):
        d = rng.choice(legal_steps(d, ["C_I+"])).state
    return d


def states(offset: int, limit: int | None) -> list[tuple[str, Diagram]]:
    out = [(f"<={3}", d) for lev in levels(3) for d in lev]
    if limit:
        out = random.Random(offset).sample(out, min(limit, len(out)))
    rng = random.Random(offset + 7)
    out += [("4", random_state(4, rng)) for _ in range(50)]
    out += [("5", random_state(5, rng)) for _ in range(50)]
    return out


def run(args) -> None:
    """The range in chunks of ``CHUNK`` states, each in a fresh process: pybullet never frees a
    visual mesh (removing the body or disconnecting does not), ~8 MB per rendered rope."""
    offset = OFFSET[args.range]
    items = list(enumerate(states(offset, args.limit)))
    counts: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    reasons: collections.Counter = collections.Counter()
    frames, wrong = [], []
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=ctx, max_tasks_per_child=1) as pool:
        chunks = [items[i : i + CHUNK] for i in range(0, len(items), CHUNK)]
        for c, r, f, w in pool.map(
            _chunk,
            chunks,
            *zip(*[(offset, args.scale, args.noise_mm, args.dump)] * len(chunks), strict=True),
        ):
            for group, counter in c.items():
                counts[group].update(counter)
            reasons.update(r)
            frames += f[: max(0, args.time_frames - len(frames))]
            wrong += w
    report(args, counts, reasons, wrong)
    timing(frames)


def _chunk(items, offset: int, scale: float, noise_mm: float, dump: str | None = None):
    """Render and recognise ``items`` ((k, (group, state)) pairs) in one pybullet client."""
    cam = camera_for_noise(noise_mm)
    scene = Scene.open()
    counts: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    reasons: collections.Counter = collections.Counter()
    frames, wrong = [], []
    for k, (group, d) in items:
        rng = np.random.default_rng(offset + k)
        try:
            chain = placed_chain(d, rng, scale)
        except EmbedError:
            counts[group]["not embedded"] += 1
            continue
        frame = capture(scene, chain, cam, rng)
        if len(frames) < 20:
            frames.append(frame)
        if dump:
            truth = "|".join(canonical_code(x) for x in (d, d.reversed()))
            _dump(dump, f"{group[-1]}-{offset + k:06d}", frame, chain, truth)
        try:
            got = recognize_depth(frame.depth, frame.K, frame.pose).state
        except RecognitionError as exc:
            counts[group]["refused"] += 1
            reasons[str(exc).split(" at ")[0].split(" (")[0][:70]] += 1
            continue
        ok = got in (d, d.reversed())
        counts[group]["recognised" if ok else "WRONG"] += 1
        if not ok:
            wrong.append((k, d))
    scene.close()
    return dict(counts), reasons, frames, wrong


def report(args, counts, reasons, wrong) -> None:
    print(f"range {args.range}, scale {args.scale}, noise {args.noise_mm} mm at the table")
    total = collections.Counter()
    for group, c in sorted(counts.items()):
        total.update(c)
        line(f"crossings {group}", c)
    line("all", total)
    for text, n in reasons.most_common():
        print(f"  refused {n:4d}: {text}")
    for k, d in wrong:
        print(f"  WRONG state {k}: {d.word} {d.over}")


def line(name: str, c: collections.Counter) -> None:
    n = c["recognised"] + c["WRONG"] + c["refused"]
    ok, bad = c["recognised"], c["WRONG"]
    lo, hi = wilson(ok, n)
    wlo, whi = wilson(bad, n)
    print(
        f"{name:>14}: {ok}/{n} recognised {100 * ok / max(n, 1):.1f} % "
        f"[{100 * lo:.1f}, {100 * hi:.1f}], refused {c['refused']}, "
        f"wrong {bad} [{100 * wlo:.1f}, {100 * whi:.1f}] %"
        + (f", not embedded {c['not embedded']}" if c["not embedded"] else "")
    )


def timing(frames) -> None:
    times = []
    for fr in frames:
        for _ in range(5):
            t0 = time.perf_counter()
            try:
                recognize_depth(fr.depth, fr.K, fr.pose)
            except RecognitionError:
                pass
            times.append(time.perf_counter() - t0)
    if times:
        times.sort()
        med = statistics.median(times) * 1e3
        p90 = times[int(0.9 * (len(times) - 1))] * 1e3
        print(f"recognize_depth 640x480: median {med:.1f} ms, p90 {p90:.1f} ms over {len(times)}")


def time_only(args) -> None:
    """Render the first ``--time-frames`` states of the range and time their recognition."""
    offset = OFFSET[args.range]
    cam = camera_for_noise(args.noise_mm)
    scene = Scene.open()
    frames = []
    for k, (_, d) in enumerate(states(offset, args.limit)[: args.time_frames]):
        rng = np.random.default_rng(offset + k)
        frames.append(capture(scene, placed_chain(d, rng, args.scale), cam, rng))
    scene.close()
    timing(frames)


def settled(args) -> None:
    """Embedded states laid as the simulated rope and settled; depth against the link centres.

    Every state through 2 crossings and random 3- and 4-crossing ones (``--settled N`` in all),
    laid out by ``embed``, placed as the 60-link rope (``place_chain``) with seeded friction
    and pose, settled for up to 3 s; the arm is set aside out of view (joint 1 turned 90
    degrees), the rope is read from its link centres (the truth) and from the overhead depth
    camera, I/T oriented by the true ends' positions (as the loop does from the previous
    step). Counted: equal to the truth, refused, wrong; states whose link centres cannot be
    read (touching in the projection) are listed apart.
    """
    import pybullet as p

    from knotplan.geometry.depth import orient
    from knotplan.geometry.embed import embed
    from knotplan.geometry.recognize import recognize_code
    from knotplan.sim.camera import render_depth
    from knotplan.sim.execute import place_chain
    from knotplan.sim.perception import Perception
    from knotplan.sim.rope import rope_chain
    from knotplan.sim.world import Q_HOME, connect, create_world

    offset = OFFSET[args.range]
    rng = random.Random(offset + 11)
    pool = [d for lev in levels(2) for d in lev]
    while len(pool) < args.settled:
        pool.append(random_state(rng.choice((3, 3, 4)), rng))
    per = Perception(camera=camera_for_noise(args.noise_mm))
    client = connect()
    c = collections.Counter()
    reasons: collections.Counter = collections.Counter()
    times: list[float] = []
    for k, d in enumerate(pool[: args.settled]):
        nrng = np.random.default_rng(offset + k)
        try:
            start = place_chain(embed(d))
        except EmbedError:
            c["not embedded"] += 1
            continue
        sim = create_world(client, start, rng=nrng)
        q = Q_HOME.copy()
        q[0] += math.pi / 2
        for j, qj in zip(sim.arm.joints, q, strict=True):
            p.resetJointState(sim.arm.body, j, qj, physicsClientId=client)
        sim.command(q)
        sim.settle(3.0)
        truth_chain = rope_chain(sim.rope)
        try:
            truth = recognize_code(truth_chain)
        except RecognitionError:
            c["truth unreadable"] += 1
            continue
        cap = render_depth(client, per.camera, per.pose, nrng)
        if args.dump:
            _dump(args.dump, f"settled-{args.range}-{k:04d}", cap, truth_chain, truth)
        t0 = time.perf_counter()
        try:
            res = recognize_depth(cap.depth, cap.K, cap.pose)
        except RecognitionError as exc:
            times.append(time.perf_counter() - t0)
            c["refused"] += 1
            reasons[str(exc).split(" at ")[0].split(" (")[0][:70]] += 1
            continue
        times.append(time.perf_counter() - t0)
        _, state = orient(res, (truth_chain[0], truth_chain[-1]))
        c["recognised" if canonical_code(state) == truth else "WRONG"] += 1
    print(f"settled ropes, range {args.range}, noise {args.noise_mm} mm")
    line("settled", c)
    print(f"  truth unreadable (not counted): {c['truth unreadable']}")
    for text, n in reasons.most_common():
        print(f"  refused {n:4d}: {text}")
    if times:
        times.sort()
        med, p90 = statistics.median(times) * 1e3, times[int(0.9 * (len(times) - 1))] * 1e3
        print(f"recognize_depth 640x480 (one call a frame): median {med:.1f} ms, p90 {p90:.1f} ms")


def _dump(folder: str, name: str, cap, chain: np.ndarray, truth: str) -> None:
    """Save a frame with its true chain and state code (to re-run recognition without pybullet)."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        out / f"{name}.npz", depth=cap.depth, K=cap.K, pose=cap.pose, chain=chain, truth=truth
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--range", choices=sorted(OFFSET), default="tune")
    ap.add_argument("--scale", type=float, default=1.5)
    ap.add_argument("--noise-mm", type=float, default=1.0)
    ap.add_argument("--limit", type=int, default=None, help="sample this many states through 3")
    ap.add_argument("--time-frames", type=int, default=20)
    ap.add_argument("--time-only", action="store_true", help="only time --time-frames frames")
    ap.add_argument("--settled", type=int, default=0, help="N settled simulated ropes instead")
    ap.add_argument("--dump", default=None, help="save every frame (with the truth) in this folder")
    args = ap.parse_args()
    if args.settled:
        settled(args)
    elif args.time_only:
        time_only(args)
    else:
        run(args)


if __name__ == "__main__":
    main()
