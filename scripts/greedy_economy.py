"""Greedy extraction at the two via-point counts the suite reports, side by side: the first legible by the
rule (mean at most 2.5%, max at most 12% of the letter size) and the first the learner would accept (legible
and under its last stage's threshold, a percentage of the letter height). On a word with tall ascenders or
descenders the letter size is several letter heights, and the two differ. Prints one JSON line per text.

    .venv/bin/python scripts/greedy_economy.py quick apple --out renders/figures/greedy_economy.png
"""

import argparse
import json
from pathlib import Path

from viapoint.experiments.config import RunConfig
from viapoint.experiments.runs import replay_env
from viapoint.experiments.suite import GREEDY_LIMIT, greedy_extraction, teaching_of
from viapoint.learning.stages import Yardstick
from viapoint.media.figures import write_ink_panels

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sources", nargs="+", help="texts or recordings, e.g. quick apple")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("renders/figures/greedy_economy.png"),
        help="figure (default renders/figures/greedy_economy.png, the tracked one: rewritten)",
    )
    args = parser.parse_args()
    panels = []
    for source in args.sources:
        config = RunConfig(teaching=teaching_of(source))
        env = replay_env(config)
        yardstick = Yardstick.of(env.teaching, config.legibility)
        ex, legible_via, accepted_via = greedy_extraction(env, config, 0, GREEDY_LIMIT)
        row = {
            "source": source,
            "letter_size_mm": round(yardstick.letter_size_mm, 1),
            "letter_height_mm": round(yardstick.letter_height_mm, 1),
            "threshold_mm": round(yardstick.threshold_mm(config.stages[-1]), 2),
            "legible_via": legible_via,
            "accepted_via": accepted_via,
        }
        print(json.dumps(row), flush=True)
        for what, count in (("legible by the rule", legible_via), ("accepted by the learner", accepted_via)):
            if count is None:
                continue
            mean, peak = ex.mean_error_mm[count], ex.max_error_mm[count]
            title = (
                f"greedy {source!r}, {count} interior via-points: first {what}\n"
                f"mean {mean:.2f} mm ({yardstick.percent(mean):.1f}%), max {peak:.1f} mm "
                f"({yardstick.percent(peak):.1f}%) of the {yardstick.letter_size_mm:.0f} mm letter size; "
                f"letter height {yardstick.letter_height_mm:.0f} mm"
            )
            panels.append((env.teaching, env.path(ex.history[count]), title))
        env.close()
    print(write_ink_panels(panels, args.out))
