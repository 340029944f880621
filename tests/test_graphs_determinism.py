"""Every shipped graph at its tiny params, run twice in two fresh processes and caches: same key and digest
for every node (issue 15). A file of its own so pytest-xdist's --dist loadfile can give it a worker."""

import pytest

from splatbridge.graph import load_graph
from splatbridge.registry import get_registry
from test_graphs import GRAPHS, TINY, _run_fresh


@pytest.mark.parametrize("name", sorted(GRAPHS))
def test_graph_runs_tiny_deterministically(name, tmp_path):
    """Same graph, same params, two fresh processes and caches: same key and same digest for every node."""
    first = _run_fresh(name, tmp_path / "1")
    failed = {n: r[4] for n, r in first.items() if r[2] != "ok"}
    assert not failed, f"{name}: nodes failed: {failed}"
    assert not any(r[3] for r in first.values()), "a fresh cache gave a hit"
    g = load_graph(GRAPHS[name], overrides=TINY.get(name), registry=get_registry())
    for out in g.outputs:
        files = list((tmp_path / "1" / "run" / "outputs" / out).iterdir())
        assert files, f"output {out} wrote nothing"
    second = _run_fresh(name, tmp_path / "2")
    assert list(second) == list(first)
    differ = {n: ("key" if first[n][0] != second[n][0] else "digest") for n in first
              if first[n][:2] != second[n][:2]}
    assert not differ, f"{name}: nodes whose result differs between two fresh processes: {differ}"

