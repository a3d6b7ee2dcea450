"""Every number of docs/results/curiosity.md's tables is recomputed from the committed runs."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs/results/curiosity.md"


def _table_module():
    spec = importlib.util.spec_from_file_location("curiosity_table", ROOT / "experiments/curiosity_table.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _tables() -> list[str]:
    return re.findall(r"<!-- table:(\w+) -->", DOC.read_text(encoding="utf-8"))


def test_the_doc_has_the_ablation_tables():
    assert {"point", "ant"} <= set(_tables())


@pytest.mark.parametrize("name", _tables())
def test_table_matches_the_committed_runs(name):
    module = _table_module()
    folder = ROOT / "docs/results/curiosity" / name
    assert module.embedded(DOC, name) == module.table(folder)
