"""The `interop` marker: tests that fetch an outside tool (npx, network) run only when asked for with
`pytest -m interop`; otherwise they are deselected (reported as such, never silently skipped)."""


def pytest_configure(config):
    config.addinivalue_line("markers", "interop: runs an outside tool fetched on demand (npx splat-transform); "
                                       "select with -m interop")


def pytest_collection_modifyitems(config, items):
    if "interop" in (config.option.markexpr or ""):
        return
    keep, drop = [], []
    for it in items:
        (drop if it.get_closest_marker("interop") else keep).append(it)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep
