"""The limits on every size and range a user controls, in one place.

Each limit is checked before the work or the memory it would cost, and an
error beyond one names the value, the limit and the constant. The README's
"Limits" section lists them. Sizes were chosen with room above every
preset and suite run: the largest default run ('t', K = 282) uses a tenth
of the sample limit.
"""

from __future__ import annotations

import math
import numbers

from viapoint.errors import InvalidInput

# -- time --------------------------------------------------------------------------------
#: Longest teaching trajectory or planned movement [s] (a 60 s movement plans in about 2 s and 0.2 GB).
MAX_DURATION_S = 60.0
#: Fewest teaching samples of a trajectory, and of each pen-down stroke of a letter [samples]:
#: with two, a stroke is a straight line.
MIN_TEACHING_SAMPLES = 3
#: Most teaching samples K of a trajectory [samples] (60 s at the default 20 ms).
MAX_TEACHING_SAMPLES = 3000

# -- shapes and text ------------------------------------------------------------------------
#: Largest side of the box a trajectory is scaled into [mm] (the arm reaches about 0.6 m).
MAX_SIZE_MM = 1000.0
#: Most characters of a letter or word source [characters].
MAX_LETTER_CHARS = 40
#: Longest string in a configuration: a source, a path, a name [characters].
MAX_STRING_CHARS = 4096
#: Most points of a `check` or `render --plan` movement [points] (1000 points plan in 5 s, 0.6 GB).
MAX_PLAN_POINTS = 1000
#: Most interior via-points of a greedy extraction [via-points].
MAX_EXTRACT_VIA = 200

# -- learning -----------------------------------------------------------------------------
#: Largest trial budget of a run [trials].
MAX_TRIALS = 100_000
#: Largest via-points per primitive (``slots``), primitives per stroke (``cap``) and samples per
#: scaling unit (``per_samples``) of a stage [count]: none can exceed a trajectory's samples.
MAX_STAGE_COUNT = MAX_TEACHING_SAMPLES
#: Most numbers the agent's tables of one stage may hold: actors (slots x primitives x samples),
#: their bases and softmax preferences [numbers] (400 MB).
MAX_AGENT_NUMBERS = 50_000_000
#: Largest step size of the actors (``eta_actor``, ``eta_preference``) [1]: 50 times the paper's 2.
MAX_LEARNING_RATE = 100.0
#: Largest rate of a running mean (``eta_critic``, ``baseline_rate``) [1]: beyond 1 it overshoots
#: and, past 2, diverges.
MAX_AVERAGING_RATE = 1.0
#: Largest starting actor weight and suppression gain (``initial_weight``, ``G``) [1].
MAX_AGENT_GAIN = 1e6
#: Most primitives one trial record may list [primitives] (each spans at least one sample).
MAX_PRIMITIVES_PER_RECORD = MAX_TEACHING_SAMPLES

# -- runs, sweeps and processes ---------------------------------------------------------------
#: Most runs of one sweep or suite [runs] (expanding one takes about 2 ms).
MAX_SWEEP_RUNS = 10_000
#: Most worker processes (``--jobs``, ``--workers``) [processes].
MAX_PROCESSES = 256

# -- files --------------------------------------------------------------------------------
#: Largest configuration file, sweep spec or ``--set`` value [bytes].
MAX_CONFIG_BYTES = 1 << 20
#: Largest JSON file viapoint reads back: sweep.json, summary.json, greedy.json [bytes].
MAX_JSON_BYTES = 64 << 20
#: Longest line of ``trials.jsonl`` [bytes] (a record of 3000 via-points takes about 150 kB).
MAX_RECORD_LINE_BYTES = 1 << 20
#: Largest recording file (CSV or NPY) [bytes].
MAX_RECORDING_BYTES = 64 << 20
#: Most rows of a recording [rows].
MAX_RECORDING_ROWS = 1_000_000
#: Deepest nesting of tables and lists in TOML or JSON [levels].
MAX_NESTING_DEPTH = 32
#: Most digits of an integer in TOML or JSON [digits].
MAX_INTEGER_DIGITS = 40
#: Most numbers in one array of a checkpoint [numbers].
MAX_CHECKPOINT_NUMBERS = MAX_AGENT_NUMBERS

# -- analysis -----------------------------------------------------------------------------
#: Lowest low-pass cut-off [Hz]: below it the filter flattens handwriting strokes (2-10 Hz) to a rest.
MIN_CUTOFF_HZ = 0.5

#: The unit of each limit, as messages and the README write it.
UNITS = {
    "MAX_DURATION_S": "s",
    "MIN_TEACHING_SAMPLES": "samples",
    "MAX_TEACHING_SAMPLES": "samples",
    "MAX_SIZE_MM": "mm",
    "MAX_LETTER_CHARS": "characters",
    "MAX_STRING_CHARS": "characters",
    "MAX_PLAN_POINTS": "points",
    "MAX_EXTRACT_VIA": "via-points",
    "MAX_TRIALS": "trials",
    "MAX_STAGE_COUNT": "",
    "MAX_AGENT_NUMBERS": "numbers",
    "MAX_LEARNING_RATE": "",
    "MAX_AVERAGING_RATE": "",
    "MAX_AGENT_GAIN": "",
    "MAX_PRIMITIVES_PER_RECORD": "primitives",
    "MAX_SWEEP_RUNS": "runs",
    "MAX_PROCESSES": "processes",
    "MAX_CONFIG_BYTES": "bytes",
    "MAX_JSON_BYTES": "bytes",
    "MAX_RECORD_LINE_BYTES": "bytes",
    "MAX_RECORDING_BYTES": "bytes",
    "MAX_RECORDING_ROWS": "rows",
    "MAX_NESTING_DEPTH": "levels",
    "MAX_INTEGER_DIGITS": "digits",
    "MAX_CHECKPOINT_NUMBERS": "numbers",
    "MIN_CUTOFF_HZ": "Hz",
}


def show(value) -> str:
    """A number as a message writes it, even one too large to print in full."""
    if isinstance(value, bool):
        return repr(value)
    if isinstance(value, numbers.Integral):
        value = int(value)
        if value.bit_length() > 64:
            try:
                return f"an integer of {len(str(abs(value)))} digits"
            except ValueError:  # beyond Python's digit limit str() raises
                return f"an integer of about {int(value.bit_length() * math.log10(2)) + 1} digits"
        return str(value)
    if isinstance(value, float):
        return f"{value:g}"
    return repr(value)


def limit_text(name: str) -> str:
    """'60 s (MAX_DURATION_S)': a limit as a message names it."""
    unit = UNITS[name]
    return f"{show(globals()[name])}{' ' + unit if unit else ''} ({name})"


def check_at_most(value, name: str, what: str) -> None:
    """Raise InvalidInput unless ``value`` is at most the limit ``name`` (NaN is never within)."""
    if not value <= globals()[name]:
        raise InvalidInput(f"{what} {show(value)} is over the limit of {limit_text(name)}")
