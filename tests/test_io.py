"""Result-file helpers: the docs-table rewrite used by the benchmarks."""

import pytest

from jboom._io import replace_marked_section

BEGIN, END = "<!-- table:begin -->", "<!-- table:end -->"


def test_replace_marked_section_keeps_the_rest(tmp_path):
    path = tmp_path / "page.md"
    path.write_text(f"intro\n{BEGIN}\nold table\n{END}\noutro\n")
    replace_marked_section(path, BEGIN, END, f"{BEGIN}\nnew table\n{END}")
    assert path.read_text() == f"intro\n{BEGIN}\nnew table\n{END}\noutro\n"
    assert [p.name for p in tmp_path.iterdir()] == ["page.md"]  # no partial file left


def test_replace_marked_section_needs_both_markers_once(tmp_path):
    path = tmp_path / "page.md"
    path.write_text(f"intro\n{BEGIN}\nno end marker\n")
    with pytest.raises(ValueError, match="exactly one"):
        replace_marked_section(path, BEGIN, END, "x")
    assert path.read_text() == f"intro\n{BEGIN}\nno end marker\n"
