"""benchmarks/run_all.py replaces only the sections of docs/performance.md it writes."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from run_all import merge  # noqa: E402

OLD = "# Performance\nMeasured then.\n## Batched\nold table\n## Topology\nkept\n## ORCA\nold orca\n"
NEW = "# Performance\nMeasured now.\n## Batched\nnew table\n## ORCA\nnew orca\n## Config\nnew\n"


def test_the_sections_it_writes_are_replaced_and_the_others_kept_in_place():
    assert merge(OLD, NEW) == ("# Performance\nMeasured now.\n## Batched\nnew table\n## Topology\nkept\n"
                               "## ORCA\nnew orca\n## Config\nnew\n")


def test_a_first_run_writes_the_new_page_and_a_rerun_changes_nothing():
    assert merge("", NEW) == NEW
    assert merge(NEW, NEW) == NEW
    page = (Path(__file__).resolve().parents[1] / "docs" / "performance.md").read_text()
    assert merge(page, page) == page


def test_a_last_section_without_a_newline_is_kept_whole():
    assert merge("# P\n## Kept\nlast line", "# P\n## New\nx\n") == "# P\n## Kept\nlast line\n## New\nx\n"
