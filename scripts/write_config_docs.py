"""Write docs/configuration.md, the configuration reference, from the configuration classes.

Usage: python scripts/write_config_docs.py [--check]

Run it after changing a configuration field, its default, a preset or a field's docstring;
tests/test_docs.py fails until the file is current. ``--check`` writes nothing and exits 1 if
the file is out of date.
"""

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's viapoint, whatever is installed
from viapoint.experiments.config import reference_markdown  # noqa: E402
from viapoint.io import atomic_write_text  # noqa: E402

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the file is out of date, writing nothing")
    args = parser.parse_args()
    path = ROOT / "docs" / "configuration.md"
    if args.check:
        current = path.read_text() == reference_markdown()
        print(f"{path} is {'current' if current else 'out of date'}")
        sys.exit(0 if current else 1)
    atomic_write_text(path, reference_markdown())
    print(f"wrote {path}")
