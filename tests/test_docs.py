"""The documentation that is generated from the code is current."""

from pathlib import Path

from viapoint.experiments.config import REFERENCE_COMMAND, keys, reference_markdown
from viapoint.experiments.presets import preset

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_the_configuration_reference_is_current():
    text = (DOCS / "configuration.md").read_text()
    assert text == reference_markdown(), f"docs/configuration.md is out of date: run {REFERENCE_COMMAND}"


def test_the_configuration_reference_has_a_row_with_a_unit_and_a_meaning_for_every_key():
    rows = {
        line.split("|")[1].strip().strip("`"): line.split("|")[2:6]
        for line in reference_markdown().splitlines()
        if line.startswith("| `")
    }
    assert list(rows) == keys(preset("default"))
    for key, (default, paper, unit, meaning) in rows.items():
        assert default.strip() and paper.strip() and unit.strip() and len(meaning.strip()) > 10, key
