"""The report's face table starts with a per-type summary (issue 17 item 4): faces, CAD area, area found with
the right type, found as another type, missed; numbers checked against sums over the rows."""

import re

import numpy as np

from splatbridge.nodes.report.html import _face_type_summary


def test_face_type_summary_sums_the_rows():
    rng = np.random.default_rng(3)
    types = ["plane", "cylinder", "cone"]
    rows = [{"face": i, "type": types[i % 3], "area": float(rng.uniform(1, 5)),
             "pred": [None, types[i % 3], "sphere"][int(rng.integers(0, 3))]} for i in range(60)]
    out = _face_type_summary(rows)
    for t in types:
        rs = [r for r in rows if r["type"] == t]
        cells = re.search(rf"<tr><td>{t}</td>(.*?)</tr>", out).group(1)
        vals = [float(v) for v in re.findall(r"<td>([0-9.e+-]+)", cells)]
        n, area, ok, wrong, miss = vals[0], vals[1], vals[2], vals[3], vals[4]
        assert n == len(rs)
        assert np.isclose(area, sum(r["area"] for r in rs), rtol=1e-3)
        assert np.isclose(ok, sum(r["area"] for r in rs if r["pred"] == t), rtol=1e-3)
        assert np.isclose(wrong, sum(r["area"] for r in rs if r["pred"] not in (None, t)), rtol=1e-3)
        assert np.isclose(miss, sum(r["area"] for r in rs if r["pred"] is None), rtol=1e-3)
        assert np.isclose(ok + wrong + miss, area, rtol=1e-3)
