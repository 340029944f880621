"""`splatbridge explain`: per node, would it hit the cache, and if not, what changed since the last run.

With a graph validated against the op manifest (the CLI), code identities come from the manifest, so
nothing of the methods is imported: the keys are the ones a run computes (tests/engine/test_manifest.py).
"""

from __future__ import annotations

from .cache import Cache, CodeIdentity, key_of
from .graph import Graph
from .runner import key_identity, node_material


def explain(graph: Graph, cache: Cache) -> list[dict]:
    """Rows {node, op, status: hit|miss|depends, reasons: [...]}, in run order, without running anything."""
    last = cache.last_graph_run(graph.name)
    idents = {}
    digests: dict[str, str | None] = {}
    rows = []
    for name in graph.order:
        b = graph.nodes[name]
        unknown = [src for src in b.inputs.values() if digests.get(src) is None]
        ins = {inp: digests.get(src) for inp, src in b.inputs.items()}
        for i in b.spec.inputs:
            ins.setdefault(i.name, None)
        if b.spec.op not in idents:
            idents[b.spec.op] = key_identity(b.spec)
        material, modules = node_material(b, ins, *idents[b.spec.op])
        reasons: list[str] = []
        if unknown:
            status = "depends"
            reasons.append(f"re-runs if {', '.join(sorted(set(unknown)))} produce(s) a different output "
                           f"(early cutoff: identical output still hits)")
            digests[name] = None
        else:
            m = cache.lookup(key_of(material))
            if m is not None:
                status = "hit"
                digests[name] = m.digest
            else:
                status = "miss"
                digests[name] = None
                prev = last.get(name)
                reasons += _diff(prev, material, modules) if prev else ["never run (or the cache was cleared)"]
        rows.append({"node": name, "op": b.spec.op, "status": status, "reasons": reasons,
                     "key": None if unknown else key_of(material)})
    return rows


def _diff(prev: dict, material: dict, modules: dict[str, str]) -> list[str]:
    old = prev.get("material", {})
    out = []
    if old.get("op") != material["op"]:
        out.append(f"op changed: {old.get('op')} -> {material['op']}")
    if old.get("version") != material["version"]:
        out.append(f"node version changed: {old.get('version')} -> {material['version']}")
    if old.get("code") != material["code"]:
        old_mods = prev.get("modules", {})
        changed = sorted(m for m in set(old_mods) | set(modules) if old_mods.get(m) != modules.get(m))
        out.append("code changed: " + (", ".join(changed) if changed else "node source"))
    for k in sorted(set(old.get("params", {})) | set(material["params"])):
        a, b = old.get("params", {}).get(k), material["params"].get(k)
        if a != b:
            out.append(f"param '{k}': {a!r} -> {b!r}")
    for k in sorted(set(old.get("inputs", {})) | set(material["inputs"])):
        if old.get("inputs", {}).get(k) != material["inputs"].get(k):
            out.append(f"input '{k}' changed")
    if old.get("distribution") != material["distribution"]:
        out.append(f"distribution changed: {old.get('distribution')} -> {material['distribution']}")
    a, b = old.get("dependencies", {}), material.get("dependencies", {})
    changed = [f"{d} {a.get(d, 'absent')} -> {b.get(d, 'absent')}" for d in sorted(set(a) | set(b)) if a.get(d) != b.get(d)]
    if changed:
        out.append("dependency versions changed: " + ", ".join(changed))
    if old.get("settings") != material.get("settings"):
        out.append(f"settings changed: {old.get('settings')} -> {material.get('settings')}")
    if old.get("threads") != material.get("threads"):
        out.append(f"thread counts changed: {old.get('threads')} -> {material.get('threads')}")
    if old.get("scheme") != material.get("scheme"):
        out.append(f"cache key scheme changed: {old.get('scheme')} -> {material.get('scheme')}")
    return out or ["entry missing from the cache (evicted by gc or corrupt)"]
