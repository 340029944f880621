"""STEP I/O for CadModel (labelled, coloured assembly) and BRep (one shape), via OCP's XCAF.

An assembly is written flat: a root product named after the model, one component per part in order, the
part's product name = its label, its colour on the product, its placement as the component location (so
the part's geometry stays in its local frame, and a re-read part tessellates exactly as before).
Readers validate: missing, empty, corrupt or shape-less files raise InputError naming the file.
"""

from __future__ import annotations

import re
from pathlib import Path

from . import atomic
from .errors import InputError

_TIMESTAMP = "2000-01-01T00:00:00"  # fixed: equal models give equal files

# presentation (colour) entities: XCAF writes them iterating a map keyed by shape addresses, so their
# order, and so their numbers, differ between processes; _canonical_styles renumbers them
_STYLE_TYPES = frozenset({
    "MECHANICAL_DESIGN_GEOMETRIC_PRESENTATION_REPRESENTATION", "STYLED_ITEM", "OVER_RIDING_STYLED_ITEM",
    "PRESENTATION_STYLE_ASSIGNMENT", "PRESENTATION_STYLE_BY_CONTEXT", "SURFACE_STYLE_USAGE",
    "SURFACE_SIDE_STYLE", "SURFACE_STYLE_FILL_AREA", "FILL_AREA_STYLE", "FILL_AREA_STYLE_COLOUR",
    "COLOUR_RGB", "DRAUGHTING_PRE_DEFINED_COLOUR", "CURVE_STYLE", "DRAUGHTING_PRE_DEFINED_CURVE_FONT",
    "PRESENTATION_LAYER_ASSIGNMENT", "INVISIBILITY",
})
_TOKEN = re.compile(r"'(?:[^']|'')*'|#(\d+)")  # a quoted string (skipped) or a reference
_SPACE = re.compile(r"('(?:[^']|'')*')|\s+")  # a quoted string (kept) or whitespace (dropped)
_ENTITY_START = re.compile(r"(?m)^(?=#\d+\s*=)")
_STATICS_SET = False


def _step_statics() -> None:
    """OCCT's STEP writer settings are process-wide (Interface_Static): set them once, to the same
    values for every writer, instead of per call (writers on two threads never see a half-set state)."""
    global _STATICS_SET
    if _STATICS_SET:
        return
    from OCP.Interface import Interface_Static
    from OCP.STEPCAFControl import STEPCAFControl_Controller
    from OCP.STEPControl import STEPControl_Controller

    STEPControl_Controller.Init_s()
    STEPCAFControl_Controller.Init_s()
    Interface_Static.SetIVal_s("write.surfacecurve.mode", 1)
    Interface_Static.SetCVal_s("write.step.schema", "AP214IS")
    Interface_Static.SetCVal_s("write.step.unit", "MM")
    _STATICS_SET = True


def _refs(body: str) -> list[int]:
    return [int(m.group(1)) for m in _TOKEN.finditer(body) if m.group(1)]


def _canonical_styles(text: str) -> str:
    """Renumber the presentation entities of a STEP file in a canonical order.

    Every other entity keeps its number (their order comes from the model, which is deterministic).
    Style trees are ordered by their content with references to geometry kept as numbers, then numbered
    depth-first into the same set of numbers they had, so equal models give byte-identical files.
    """
    start = text.find("\nDATA;")
    end = text.find("\nENDSEC;", start)
    if start < 0 or end < 0:
        return text
    data = text[start + len("\nDATA;"):end]
    chunks = _ENTITY_START.split(data)
    lead, ents = chunks[0], {}
    for c in chunks[1:]:
        n = int(c[1:c.index("=")].strip())
        ents[n] = c
    kind = {}
    for n, body in ents.items():
        m = re.match(r"#\d+\s*=\s*\(?\s*([A-Z_0-9]+)", body)
        kind[n] = m.group(1) if m else ""
    unstable = {n for n in ents if kind[n] in _STYLE_TYPES}
    if not unstable:
        return text
    # OCCT wraps long lines at a column that depends on the numbers' widths: style bodies go on one line
    for n in unstable:
        ents[n] = f"#{n} = " + _SPACE.sub(lambda m: m.group(1) or "", ents[n].split("=", 1)[1]) + "\n"
    refs = {n: _refs(ents[n].split("=", 1)[1]) for n in unstable}
    memo: dict[int, str] = {}

    def key(n: int, depth: int = 0) -> str:
        if n not in memo:
            body = ents[n].split("=", 1)[1]
            memo[n] = _TOKEN.sub(lambda m: m.group(0) if not m.group(1) or int(m.group(1)) not in unstable
                                 or depth > 64 else "{" + key(int(m.group(1)), depth + 1) + "}", body)
        return memo[n]

    inner = {r for n in unstable for r in refs[n] if r in unstable}
    roots = sorted((n for n in unstable if n not in inner), key=key)
    order: list[int] = []
    seen: set[int] = set()

    def visit(n: int) -> None:
        stack = [n]
        while stack:
            x = stack.pop()
            if x in seen:
                continue
            seen.add(x)
            order.append(x)
            stack.extend(r for r in reversed(refs[x]) if r in unstable and r not in seen)

    for r in roots:
        visit(r)
    for n in sorted(unstable - seen, key=key):  # cycles without a root (not written by OCCT)
        visit(n)
    new = dict(zip(order, sorted(unstable)))

    def renumber(body: str) -> str:
        return _TOKEN.sub(lambda m: m.group(0) if not m.group(1) or int(m.group(1)) not in new
                          else f"#{new[int(m.group(1))]}", body)

    out = {}
    for n, body in ents.items():
        nn = new.get(n, n)
        head, eq, rest = body.partition("=")
        out[nn] = f"#{nn} = {renumber(rest).lstrip()}" if n in new else (head + eq + renumber(rest))
    body = "".join(out[n] if out[n].endswith("\n") else out[n] + "\n" for n in sorted(out))
    return text[:start + len("\nDATA;")] + lead + body[:-1] + text[end:]


def _quiet():
    from OCP.Message import Message, Message_Gravity

    for printer in Message.DefaultMessenger_s().Printers():
        printer.SetTraceLevel(Message_Gravity.Message_Fail)


def _header(writer, name: str) -> None:
    from OCP.APIHeaderSection import APIHeaderSection_MakeHeader
    from OCP.TCollection import TCollection_HAsciiString

    header = APIHeaderSection_MakeHeader(writer.Writer().Model())
    if not header.IsDone():
        header = APIHeaderSection_MakeHeader(0)
        header.Apply(writer.Writer().Model())
    header.SetName(TCollection_HAsciiString(name))
    header.SetTimeStamp(TCollection_HAsciiString(_TIMESTAMP))
    header.SetOriginatingSystem(TCollection_HAsciiString("splatbridge"))


def _shape_of(part, where: str):
    shape = getattr(part, "wrapped", part)
    if shape is None or shape.IsNull():
        raise InputError(f"{where}: empty shape")
    return shape


def _step_product_names(path: Path) -> list[str]:
    text = path.read_text(errors="replace")
    return [m.replace("''", "'") for m in re.findall(r"=\s*PRODUCT\('((?:[^']|'')*)'", text)]


def write_step_assembly(model, path) -> None:
    """Write ``model`` (CadModel) as an AP214 STEP assembly: product names = labels, colours kept.

    Written atomically; the product names in the written file are checked against the labels.
    """
    from OCP.IFSelect import IFSelect_ReturnStatus
    from OCP.Quantity import Quantity_Color, Quantity_TypeOfColor
    from OCP.STEPCAFControl import STEPCAFControl_Writer
    from OCP.STEPControl import STEPControl_StepModelType
    from OCP.TCollection import TCollection_ExtendedString
    from OCP.TDataStd import TDataStd_Name
    from OCP.TDocStd import TDocStd_Document
    from OCP.TopLoc import TopLoc_Location
    from OCP.XCAFApp import XCAFApp_Application
    from OCP.XCAFDoc import XCAFDoc_ColorGen, XCAFDoc_ColorSurf, XCAFDoc_DocumentTool
    from OCP.XSControl import XSControl_WorkSession

    path = Path(path)
    if not model.parts:
        raise InputError(f"{path}: refusing to write a STEP assembly with no parts (model '{model.name}')")
    source = getattr(model, "_step_source", None)
    if source is not None and _unchanged(model, source):
        # a model read from STEP and not modified is written back byte for byte: re-translating would
        # re-parametrise periodic curves, so save -> load -> save keeps the artifact's digest
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic.write_bytes(path, source["bytes"])
        return
    _quiet()
    _step_statics()
    doc = TDocStd_Document(TCollection_ExtendedString("XmlOcaf"))
    app = XCAFApp_Application.GetApplication_s()
    app.NewDocument(TCollection_ExtendedString("MDTV-XCAF"), doc)
    app.InitDocument(doc)
    XCAFDoc_DocumentTool.SetLengthUnit_s(doc, 0.001)  # mm
    shapes = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    colors = XCAFDoc_DocumentTool.ColorTool_s(doc.Main())
    shapes.SetAutoNaming_s(False)
    from OCP.BRepBuilderAPI import BRepBuilderAPI_Copy

    root = shapes.NewShape()
    TDataStd_Name.Set_s(root, TCollection_ExtendedString(model.name))
    added = []
    for i, (part, label, rgb) in enumerate(zip(model.parts, model.labels, model.colors)):
        shape = _shape_of(part, f"{path}: part {i} '{label}'")
        local = shape.Located(TopLoc_Location())
        if any(local.IsPartner(other) for other in added):
            # XCAF would merge parts sharing one B-rep (the 3 planets) into one product and keep only the
            # last name: give each labelled part its own product (an exact copy of the geometry)
            local = BRepBuilderAPI_Copy(local, True, False).Shape()
        added.append(local)
        ref = shapes.AddShape(local, False, False)
        TDataStd_Name.Set_s(ref, TCollection_ExtendedString(label))
        col = Quantity_Color(float(rgb[0]), float(rgb[1]), float(rgb[2]), Quantity_TypeOfColor.Quantity_TOC_RGB)
        colors.SetColor(ref, col, XCAFDoc_ColorGen)
        colors.SetColor(ref, col, XCAFDoc_ColorSurf)
        comp = shapes.AddComponent(root, ref, shape.Location())
        TDataStd_Name.Set_s(comp, TCollection_ExtendedString(f"o1.{i + 1}"))
    shapes.UpdateAssemblies()

    session = XSControl_WorkSession()
    writer = STEPCAFControl_Writer(session, False)
    writer.SetColorMode(True)
    writer.SetNameMode(True)
    writer.SetLayerMode(False)
    _header(writer, model.name)
    if not writer.Transfer(doc, STEPControl_StepModelType.STEPControl_AsIs):
        raise InputError(f"{path}: OCP could not translate model '{model.name}' to STEP")
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic.target(path) as tmp:
        if writer.Write(str(tmp)) != IFSelect_ReturnStatus.IFSelect_RetDone:
            raise InputError(f"{path}: OCP failed to write the STEP file")
        _renumber_occurrences(tmp)
        names = _step_product_names(tmp)
        lost = [lb for lb in model.labels if lb.isascii() and lb not in names]
        if lost:
            raise InputError(f"{path}: part label(s) {lost} missing from the written STEP products {names}")


def _renumber_occurrences(path: Path) -> None:
    """OCP numbers NEXT_ASSEMBLY_USAGE_OCCURRENCE ids with a process-wide counter; renumber them 1..N
    in file order, and put the colour entities in canonical order, so equal models give equal files."""
    text = path.read_text()
    counter = iter(range(1, 1 << 30))
    new = re.sub(r"NEXT_ASSEMBLY_USAGE_OCCURRENCE\('[^']*'", lambda _: f"NEXT_ASSEMBLY_USAGE_OCCURRENCE('{next(counter)}'", text)
    new = _canonical_styles(new)
    if new != text:
        path.write_text(new)


def _unchanged(model, source: dict) -> bool:
    # same part objects AND same B-rep + placement (build123d's in-place ``move`` keeps the object)
    return (len(model.parts) == len(source["parts"])
            and all(a is b and getattr(a, "wrapped", a).IsEqual(w)
                    for a, b, w in zip(model.parts, source["parts"], source["shapes"]))
            and list(model.labels) == source["labels"] and model.name == source["name"]
            and len(model.colors) == len(source["colors"])
            and all(abs(float(x) - y) <= 1e-6 for c, d in zip(model.colors, source["colors"]) for x, y in zip(c, d)))


def _read_doc(path: Path):
    from OCP.IFSelect import IFSelect_ReturnStatus
    from OCP.STEPCAFControl import STEPCAFControl_Reader
    from OCP.TCollection import TCollection_ExtendedString
    from OCP.TDocStd import TDocStd_Document
    from OCP.XCAFApp import XCAFApp_Application

    _check_file(path)
    _quiet()
    doc = TDocStd_Document(TCollection_ExtendedString("XmlOcaf"))
    app = XCAFApp_Application.GetApplication_s()
    app.NewDocument(TCollection_ExtendedString("MDTV-XCAF"), doc)
    reader = STEPCAFControl_Reader()
    reader.SetNameMode(True)
    reader.SetColorMode(True)
    reader.SetLayerMode(False)
    try:
        status = reader.ReadFile(str(path))
    except Exception as exc:  # OCP raises Standard_Failure subclasses on garbage
        raise InputError(f"{path}: not a readable STEP file ({type(exc).__name__}: {exc})") from None
    if status != IFSelect_ReturnStatus.IFSelect_RetDone:
        raise InputError(f"{path}: not a readable STEP file (reader status {str(status).split('.')[-1]})")
    if reader.Reader().NbRootsForTransfer() == 0:
        raise InputError(f"{path}: STEP file contains no shapes (no transferable roots)")
    try:
        ok = reader.Transfer(doc)
    except Exception as exc:
        raise InputError(f"{path}: STEP file could not be translated to shapes ({type(exc).__name__}: {exc})") from None
    if not ok:
        raise InputError(f"{path}: STEP file could not be translated to shapes")
    return doc


def _check_file(path: Path) -> None:
    if not path.exists():
        raise InputError(f"{path}: file not found")
    if not path.is_file():
        raise InputError(f"{path}: not a file")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty file (0 bytes), expected a STEP file")
    with open(path, "rb") as fh:
        head = fh.read(64)
    if not head.lstrip().startswith(b"ISO-10303-21"):
        raise InputError(f"{path}: not a STEP file (expected it to start with 'ISO-10303-21;', got {head[:20]!r})")


def _label_name(label) -> str | None:
    from OCP.TDataStd import TDataStd_Name

    attr = TDataStd_Name()
    if label.FindAttribute(TDataStd_Name.GetID_s(), attr):
        return attr.Get().ToExtString()
    return None


def _label_color(label):
    from OCP.Quantity import Quantity_Color
    from OCP.XCAFDoc import XCAFDoc_ColorCurv, XCAFDoc_ColorGen, XCAFDoc_ColorSurf, XCAFDoc_ColorTool

    col = Quantity_Color()
    for kind in (XCAFDoc_ColorSurf, XCAFDoc_ColorGen, XCAFDoc_ColorCurv):
        if XCAFDoc_ColorTool.GetColor_s(label, kind, col):
            return [col.Red(), col.Green(), col.Blue()]
    return None


def read_step_parts(path) -> tuple[str, list, list[str], list[list[float]]]:
    """(name, parts, labels, colours) of a STEP file: one part per leaf product (nested assemblies
    flattened in order, placements composed); labels from product names (``part_N`` where unnamed, made
    unique), colours from the product or component (grey where none). ``splatbridge.artifacts.cad.
    read_step_assembly`` makes the CadModel of them (this module imports no artifact type)."""
    from OCP.collections import Sequence_TDF_Label
    from OCP.TDF import TDF_Label
    from OCP.TopLoc import TopLoc_Location
    from OCP.XCAFDoc import XCAFDoc_DocumentTool, XCAFDoc_ShapeTool

    path = Path(path)
    doc = _read_doc(path)
    tool = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    free = Sequence_TDF_Label()
    tool.GetFreeShapes(free)
    parts, labels, colors = [], [], []
    name = None

    def walk(label, loc, inherited_color):
        if XCAFDoc_ShapeTool.IsAssembly_s(label):
            comps = Sequence_TDF_Label()
            XCAFDoc_ShapeTool.GetComponents_s(label, comps)
            for i in range(1, comps.Length() + 1):
                comp = comps.Value(i)
                ref = TDF_Label()
                XCAFDoc_ShapeTool.GetReferredShape_s(comp, ref)
                cloc = loc.Multiplied(XCAFDoc_ShapeTool.GetLocation_s(comp))
                walk(ref, cloc, _label_color(comp) or _label_color(label) or inherited_color)
            return
        shape = XCAFDoc_ShapeTool.GetShape_s(label)
        if shape.IsNull():
            return
        parts.append(shape.Located(loc.Multiplied(shape.Location())))
        labels.append(_label_name(label) or f"part_{len(parts)}")
        colors.append(_label_color(label) or inherited_color or [0.7, 0.7, 0.7])

    for i in range(1, free.Length() + 1):
        lab = free.Value(i)
        if name is None and XCAFDoc_ShapeTool.IsAssembly_s(lab):
            name = _label_name(lab)
        walk(lab, TopLoc_Location(), None)
    if not parts:
        raise InputError(f"{path}: STEP file contains no shapes")
    seen: dict[str, int] = {}
    for i, lb in enumerate(labels):  # CadModel needs unique labels: suffix repeats deterministically
        if lb in seen:
            seen[lb] += 1
            labels[i] = f"{lb}_{seen[lb]}"
        else:
            seen[lb] = 1
    return name or path.stem, [_wrap(p) for p in parts], labels, colors


def _wrap(shape):
    """build123d wrapper of the right type for a TopoDS shape."""
    import build123d as bd

    return bd.Shape.cast(shape)


def write_step_shape(shape, path) -> None:
    """Write one shape (build123d or TopoDS) as STEP, atomically."""
    from OCP.IFSelect import IFSelect_ReturnStatus
    from OCP.STEPControl import STEPControl_StepModelType, STEPControl_Writer

    path = Path(path)
    s = _shape_of(shape, str(path))
    _quiet()
    _step_statics()
    writer = STEPControl_Writer()
    if writer.Transfer(s, STEPControl_StepModelType.STEPControl_AsIs) != IFSelect_ReturnStatus.IFSelect_RetDone:
        raise InputError(f"{path}: OCP could not translate the shape to STEP")
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic.target(path) as tmp:
        if writer.Write(str(tmp)) != IFSelect_ReturnStatus.IFSelect_RetDone:
            raise InputError(f"{path}: OCP failed to write the STEP file")


def read_step_shape(path):
    """Read a STEP file as one build123d shape (the single root shape, or a Compound of all roots)."""
    from OCP.IFSelect import IFSelect_ReturnStatus
    from OCP.STEPControl import STEPControl_Reader

    path = Path(path)
    _check_file(path)
    _quiet()
    reader = STEPControl_Reader()
    try:
        status = reader.ReadFile(str(path))
    except Exception as exc:
        raise InputError(f"{path}: not a readable STEP file ({type(exc).__name__}: {exc})") from None
    if status != IFSelect_ReturnStatus.IFSelect_RetDone:
        raise InputError(f"{path}: not a readable STEP file (reader status {str(status).split('.')[-1]})")
    if reader.TransferRoots() == 0:
        raise InputError(f"{path}: STEP file contains no shapes")
    shape = reader.OneShape()
    if shape.IsNull():
        raise InputError(f"{path}: STEP file contains no shapes")
    return _wrap(shape)
