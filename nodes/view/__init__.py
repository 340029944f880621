"""`splatbridge view PATH`: an interactive viser scene of a run dir (every node output a toggle) or one file
(3DGS / mesh PLY, GLB, STEP, transforms.json). ``scene`` is the model (layers of plain numpy items),
``layers`` turns artifacts into layers, ``sources`` paths into scenes, ``server`` puts them on viser, ``cli``
is the subcommand (the ``splatbridge.cli`` entry point group, so the engine never imports this package)."""
