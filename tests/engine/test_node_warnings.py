"""Warnings a node shows reach run.json and its cache manifest, and a cache hit replays them."""

import json

from splatbridge.cache import Cache
from splatbridge.graph import validate
from splatbridge.runner import run_graph

WARNING = {
    "name": "warning",
    "nodes": {
        "a": {"op": "test.const", "params": {"value": 10.0}},
        "w": {"op": "test.warn", "inputs": {"a": "a"}, "params": {"dropped": 4}},
        "quiet": {"op": "test.add", "inputs": {"a": "a"}},
    },
    "outputs": ["w", "quiet"],
}


def test_warnings_are_kept_with_the_node_and_replayed_on_a_hit(chain_registry, tmp_path, recwarn):
    g = validate(WARNING, chain_registry)
    cache = Cache(tmp_path / "c")
    first = run_graph(g, cache=cache, run_dir=tmp_path / "run1", workers=2)
    assert first.records["w"].warnings == ["UserWarning: test.warn: dropped 4 elements"]
    assert first.records["quiet"].warnings == [] and first.records["a"].warnings == []
    assert first.artifact("w")["value"] == 6.0
    rec = json.loads((tmp_path / "run1" / "run.json").read_text())
    assert rec["nodes"]["w"]["warnings"] == ["UserWarning: test.warn: dropped 4 elements"]
    assert any("dropped 4 elements" in str(w.message) for w in recwarn)  # still shown to the log

    again = run_graph(g, cache=cache, run_dir=tmp_path / "run2", workers=2)
    assert again.records["w"].hit
    assert again.records["w"].warnings == ["UserWarning: test.warn: dropped 4 elements"]
    manifest = json.loads((tmp_path / "c" / "keys" / f"{again.records['w'].key}.json").read_text())
    assert manifest["warnings"] == ["UserWarning: test.warn: dropped 4 elements"]
