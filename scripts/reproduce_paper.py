"""The paper's experiment over seeds 0-4, then its report beside the paper's numbers.

Usage: python scripts/reproduce_paper.py [--out sweeps/paper] [--jobs N] [--backend local|ray] [--address ADDR]

The same as ``viapoint sweep scripts/paper.toml --out sweeps/paper`` followed
by ``viapoint report sweeps/paper``: per-seed run folders, ``results.csv``,
Figs. 7, 10 and 11 across seeds, ``report.md`` and ``report.json``. A rerun
skips the finished seeds and resumes the others.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from viapoint.cli import main as viapoint

SPEC = Path(__file__).with_name("paper.toml")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="sweeps/paper", help="sweep folder (default sweeps/paper)")
    parser.add_argument("--jobs", type=int, default=None, help="worker processes (default all cores)")
    parser.add_argument("--backend", default="local", choices=("local", "ray"), help="where runs go (default local)")
    parser.add_argument("--address", default=None, help="with --backend ray: the cluster's address")
    args = parser.parse_args()
    sweep = ["sweep", str(SPEC), "--out", args.out, "--backend", args.backend]
    sweep += ["--jobs", str(args.jobs)] if args.jobs is not None else []
    sweep += ["--address", args.address] if args.address else []
    code = viapoint(sweep)
    if code == 2 or code >= 128:  # bad input, or stopped by a signal: no report of a partial sweep
        return code
    return viapoint(["report", args.out]) or code


if __name__ == "__main__":
    sys.exit(main())
