"""Named limits on what knotplan reads, draws and searches; ``docs/limits.md`` lists each one
with what a user gets past it.

Every limit is refused with a one-line error (or, for deadlines, a one-line "ran out" message),
never a traceback, a hang or a memory blow-up.
"""

from __future__ import annotations

#: Digits in any number read from text (segment, crossing, face numbers): up to 999,999,999.
MAX_NUMBER_DIGITS = 9
#: Characters in one notation text (a move, state code, P-data or Face List argument).
MAX_NOTATION_CHARS = 200_000
#: Crossings of a state given as P-data or a state code.
MAX_STATE_CROSSINGS = 5_000
#: Crossings of a state that ``draw``, ``embed`` or ``plan --draw`` will lay out.
MAX_LAYOUT_CROSSINGS = 30
#: Points of a chain that ``recognize`` will read.
MAX_CHAIN_POINTS = 200_000
#: Bytes of an input file: point chain (CSV/JSON/.npy), plan file.
MAX_INPUT_BYTES = 64 * 1024 * 1024
#: Bytes of a cost table (TOML).
MAX_COSTS_BYTES = 1024 * 1024
#: Nesting depth of JSON read from a user file or a log message.
MAX_JSON_DEPTH = 64
#: Steps of a plan file (``execute --plan``).
MAX_PLAN_STEPS = 1_000
#: Largest finite cost of one move; the word ``forbidden`` makes a move impossible.
MAX_COST = 1e9
#: Default deadline of ``knotplan plan`` (``--timeout SECONDS``).
PLAN_TIMEOUT_S = 60.0
#: Default expansion budget of ``knotplan plan`` (``--max-expansions N``): about 2 GB of search.
PLAN_MAX_EXPANSIONS = 1_000_000
#: Crossing bound of a catalogue build on one machine with the kernel (plane or sphere,
#: oriented, the paper's moves): 8 is about 13 GiB on disk and ~45 min on 2 cores.
MAX_BUILD_CROSSINGS = 8
#: Crossing bound of a kernel build that holds whole-level arrays: unoriented ends (9 bytes per
#: oriented state of a level, on disk) or moves beyond the paper's (every level's costs,
#: predecessors and moves in memory); level 8 would need 60-130 GB.
MAX_LEVEL_ARRAY_BUILD_CROSSINGS = 7
#: Crossing bound of a build on the generic builder (move sets the kernel does not run).
MAX_GENERIC_BUILD_CROSSINGS = 5
#: Moves listed by ``knotplan moves`` unless ``--limit`` says otherwise (all are counted).
MOVES_LIST_DEFAULT = 100
