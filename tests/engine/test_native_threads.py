"""Regression: native libraries loaded lazily in a worker thread after the rasteriser ran there made the
process abort at exit (heap corruption). splatbridge.nodes preloads them in the main thread."""

import subprocess
import sys
import textwrap


def test_rasteriser_then_pymeshlab_in_a_worker_thread_exits_cleanly():
    code = textwrap.dedent("""
        import threading
        from splatbridge.nodes.mesh.primitives import primitive
        from splatbridge.nodes.sample.basic import area_weighted
        from splatbridge.nodes.gaussians.initialize import from_samples
        from splatbridge.nodes.cameras.orbit import orbit
        from splatbridge.nodes.render.nodes import render_gaussians
        from splatbridge.nodes.evaluate.mesh_metrics import topology

        m = primitive(shape="sphere", size=10.0)
        g = from_samples(area_weighted(m, n=20000), sh_degree=0)
        c = orbit(m, n_views=12, width=128, height=128)

        def work():
            render_gaussians(g, c)
            topology(m.vertices, m.faces)

        t = threading.Thread(target=work)
        t.start()
        t.join()
        print("finished")
    """)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "finished" in p.stdout
