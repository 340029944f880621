"""@node(params=Model): an op's params stated once, in a pydantic config model (nerfstudio style)."""

from typing import Annotated

import pydantic
import pytest
from pydantic import Field

from splatbridge import PluginError, node
from splatbridge.artifacts import Metrics


class _Cfg(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="forbid")
    n: Annotated[int, Field(gt=0, description="how many")] = 3
    name: str = "x"


def test_config_model_is_the_params_model():
    @node("test_params.model", params=_Cfg)
    def op(m: Metrics, **params) -> Metrics:
        return Metrics({"n": _Cfg(**params).n})

    spec = op.__splatbridge__
    assert spec.params_model is _Cfg and [i.name for i in spec.inputs] == ["m"]
    assert spec.param_fields()["n"] == {"type": "int", "default": 3, "required": False, "description": "how many",
                                        "constraints": ["Gt(gt=0)"]}
    params = spec.validate_params({"n": 5}).model_dump(mode="json")
    assert params == {"n": 5, "name": "x"}
    assert spec.call({"m": Metrics({})}, params).values == {"n": 5}
    with pytest.raises(pydantic.ValidationError, match="n"):
        spec.validate_params({"n": 0})


def test_params_stated_twice_or_open_model_is_refused():
    with pytest.raises(PluginError, match="state the params once"):
        @node("test_params.twice", params=_Cfg)
        def twice(m: Metrics, *, n: int = 3) -> Metrics:
            return m

    class Open(pydantic.BaseModel):
        n: int = 1

    with pytest.raises(PluginError, match="extra='forbid'"):
        @node("test_params.open", params=Open)
        def open_(m: Metrics, **params) -> Metrics:
            return m


def test_fit_gaussians_params_are_fit_config():
    from splatbridge.nodes.fit import FitConfig
    from splatbridge.nodes.fit.nodes import fit_to_renders

    spec = fit_to_renders.__splatbridge__
    assert spec.params_model is FitConfig and len(spec.params_model.model_fields) == 43  # 38 + random_background, mask_loss, exposure, exposure_reg (issue 20), antialiased (issue 19)
