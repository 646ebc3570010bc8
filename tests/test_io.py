"""Result-file helpers: the docs-table rewrite and the report folder used by the benchmarks."""

import json

import pytest

from jboom._io.files import replace_marked_section, write_benchmark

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


def test_write_benchmark_writes_the_folder_and_the_docs_table(tmp_path):
    docs = tmp_path / "performance.md"
    docs.write_text("intro\n<!-- bench:begin -->\nold\n<!-- bench:end -->\noutro\n")
    report = {"ratio": 2.5, "provenance": {"git_revision": "abc"}}
    write_benchmark(tmp_path / "out", report, "| table |", docs, "bench")
    assert json.loads((tmp_path / "out" / "benchmark.json").read_text())["ratio"] == 2.5
    assert json.loads((tmp_path / "out" / "provenance.json").read_text()) == {"git_revision": "abc"}
    assert (tmp_path / "out" / "table.md").read_text() == "| table |"
    assert docs.read_text() == (
        "intro\n<!-- bench:begin -->\n| table |\n<!-- bench:end -->\noutro\n"
    )
