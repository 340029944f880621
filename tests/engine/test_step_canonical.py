"""STEP colour entities come out of OCCT in a memory-address order; cad_io renumbers them canonically."""

import re

from splatbridge.cad_io import _canonical_styles

HEAD = "ISO-10303-21;\nHEADER;\nFILE_NAME('x','2000-01-01T00:00:00',(''),(''),'','','');\nENDSEC;\nDATA;\n"
GEOMETRY = ("#1 = MANIFOLD_SOLID_BREP('',#2);\n#2 = CLOSED_SHELL('',());\n#3 = MANIFOLD_SOLID_BREP('',#4);\n"
            "#4 = CLOSED_SHELL('',());\n#5 = REPRESENTATION_CONTEXT('Context #1','3D');\n")
TAIL = "ENDSEC;\nEND-ISO-10303-21;\n"


def _style_block(first: int, item: int, rgb: str, wrap: str = "\n    ") -> str:
    n = first
    return (f"#{n} = MECHANICAL_DESIGN_GEOMETRIC_PRESENTATION_REPRESENTATION('',({wrap}#{n + 1}),#5);\n"
            f"#{n + 1} = STYLED_ITEM('color',(#{n + 2}),#{item});\n"
            f"#{n + 2} = PRESENTATION_STYLE_ASSIGNMENT((#{n + 3}));\n"
            f"#{n + 3} = SURFACE_STYLE_USAGE(.BOTH.,#{n + 4});\n"
            f"#{n + 4} = FILL_AREA_STYLE_COLOUR('',#{n + 5});\n"
            f"#{n + 5} = COLOUR_RGB('',{rgb});\n")


def _colour_of_item(text: str) -> dict[int, str]:
    ents = {int(m.group(1)): m.group(2) for m in re.finditer(r"(?ms)^#(\d+) = (.*?);\n", text)}
    out = {}
    for n, body in ents.items():
        if body.startswith("STYLED_ITEM"):
            refs = [int(r) for r in re.findall(r"#(\d+)", body)]
            x = refs[0]
            while not ents[x].startswith("COLOUR_RGB"):
                x = int(re.findall(r"#(\d+)", ents[x])[-1])
            out[refs[-1]] = ents[x]
    return out


def test_two_write_orders_give_one_file_with_the_same_colours():
    a = HEAD + GEOMETRY + _style_block(6, 1, "1.,0.,0.") + _style_block(12, 3, "0.,0.,1.") + TAIL
    # OCCT wraps lines where the numbers' widths put the 80th column: the same entity, wrapped elsewhere
    b = HEAD + GEOMETRY + _style_block(6, 3, "0.,0.,1.", wrap="") + _style_block(12, 1, "1.,0.,0.") + TAIL
    assert a != b
    ca, cb = _canonical_styles(a), _canonical_styles(b)
    assert ca == cb
    assert _canonical_styles(ca) == ca  # a fixed point
    assert _colour_of_item(ca) == _colour_of_item(a) == {1: "COLOUR_RGB('',1.,0.,0.)", 3: "COLOUR_RGB('',0.,0.,1.)"}
    assert ca.startswith(HEAD + GEOMETRY) and ca.endswith(TAIL)  # geometry and its numbers untouched
    assert "'Context #1'" in ca  # a '#' inside a string is not a reference


def test_a_file_without_styles_is_unchanged():
    text = HEAD + GEOMETRY + TAIL
    assert _canonical_styles(text) == text
