"""Every validation error names the file:line, the node, the field and what was expected."""

from pathlib import Path

import pytest

from splatbridge.errors import GraphError
from splatbridge.graph import load_graph

DATA = Path(__file__).parents[1] / "data" / "graphs"


def errors_of(name, reg):
    with pytest.raises(GraphError) as ei:
        load_graph(DATA / f"{name}.yaml", registry=reg)
    return str(ei.value)


def test_unknown_op_suggests(chain_registry):
    msg = errors_of("unknown_op", chain_registry)
    assert "unknown_op.yaml:4" in msg and "node 'b'" in msg and "unknown op 'test.ad'" in msg
    assert "did you mean 'test.add'" in msg


def test_unknown_input_name(chain_registry):
    msg = errors_of("unknown_input", chain_registry)
    assert "unknown_input.yaml:4" in msg and "unknown input 'aa'" in msg and "did you mean 'a'" in msg


def test_unknown_upstream_node(chain_registry):
    msg = errors_of("unknown_upstream", chain_registry)
    assert "node 'b'" in msg and "unknown node 'aa'" in msg and "did you mean 'a'" in msg


def test_missing_input(chain_registry):
    msg = errors_of("missing_input", chain_registry)
    assert "node 'b' (test.add): missing required input 'a' (Metrics)" in msg


def test_type_mismatch(chain_registry):
    msg = errors_of("type_mismatch", chain_registry)
    assert "type_mismatch.yaml:4" in msg
    assert "input 'a' expects Metrics but node 'm' (test.count) produces Mesh" in msg


def test_bad_params_all_reported(chain_registry):
    msg = errors_of("bad_param", chain_registry)
    assert "3 errors encountered" in msg
    assert "bad_param.yaml:3" in msg and "node 'm' (test.count): param 'n' should be greater than 0, got -5" in msg
    assert "param 'seconds'" in msg and "'fast'" in msg
    assert "unknown param 'valeu' (did you mean 'value'?)" in msg


@pytest.mark.parametrize("graph, expected", [
    ("cycle", ["cycle.yaml:3", "cycle: a -> c -> b -> a"]),
    ("unknown_output", ["unknown_output.yaml:4", "output 'b' is not a node"]),
    ("bad_yaml", ["bad_yaml.yaml:4", "not valid YAML"]),
    ("bad_interpolation", ["interpolation failed", "params.kk"]),
    ("unknown_key", ["unknown key 'nodes.a.parms'", "unknown key 'outputz'"]),
])
def test_graph_errors_name_the_place(chain_registry, graph, expected):
    msg = errors_of(graph, chain_registry)
    for part in expected:
        assert part in msg, (part, msg)


def test_everything_wrong_reports_everything(chain_registry):
    msg = errors_of("everything_wrong", chain_registry)
    assert "5 errors encountered" in msg
    for part in ("unknown op 'test.cnst'", "unknown node 'zz'", "missing required input 'a'",
                 "param 'n' should be greater than 0", "output 'nope' is not a node"):
        assert part in msg


def test_valid_graph_order_and_interpolation(chain_registry, tmp_path):
    p = tmp_path / "g.yaml"
    p.write_text("name: ok\nparams: {k: 4}\nnodes:\n  b: {op: test.add, inputs: {a: a}, params: {k: '${params.k}'}}\n"
                 "  a: {op: test.const}\n  unused: {op: test.const}\noutputs: [b]\n")
    g = load_graph(p, registry=chain_registry)
    assert g.order == ["a", "b"]  # unused is not needed for the outputs
    assert g.nodes["b"].params["k"] == 4.0
    g2 = load_graph(p, overrides={"params": {"k": 7}}, registry=chain_registry)
    assert g2.nodes["b"].params["k"] == 7.0


def test_cli_validate_prints_one_clear_error():
    import subprocess

    from sbtest import SPLATBRIDGE, subprocess_env

    p = subprocess.run(SPLATBRIDGE + ["validate", str(DATA / "everything_wrong.yaml")], env=subprocess_env(),
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert p.stderr.startswith("error: ") or "\nerror: " in p.stderr
    assert "Traceback" not in p.stderr
    assert "5 errors encountered" in p.stderr and "everything_wrong.yaml:6" in p.stderr
