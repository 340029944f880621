"""`splatbridge view PATH`: an interactive viser scene of a run dir (every node output a toggle) or one file
(3DGS / mesh PLY, GLB, STEP, transforms.json). ``scene`` turns paths into layers of plain numpy items,
``server`` puts them on viser, ``cli`` is the subcommand (registered through the ``splatbridge.cli`` entry
point group, so the engine never imports this package)."""
