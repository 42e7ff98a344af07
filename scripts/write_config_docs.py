"""Write docs/configuration.md, the configuration reference, from the configuration classes.

Usage: python scripts/write_config_docs.py

Run it after changing a configuration field, its default, a preset or a field's docstring;
tests/test_docs.py fails until the file is current.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's viapoint, whatever is installed
from viapoint.experiments.config import reference_markdown  # noqa: E402
from viapoint.io import atomic_write_text  # noqa: E402

if __name__ == "__main__":
    atomic_write_text(ROOT / "docs" / "configuration.md", reference_markdown())
    print(f"wrote {ROOT / 'docs' / 'configuration.md'}")
