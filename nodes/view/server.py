"""The viser side of `splatbridge view`: a Scene (nodes/view/scene.py) put on a viser server, one GUI folder
per layer with a visibility toggle, its legend and numbers, and a part filter for Gaussians."""

from __future__ import annotations

import html
import threading
import time

import numpy as np

from .scene import HELD_OUT_RGB, TRAIN_RGB, Item, Layer, Scene

READY_LINE = "splatbridge view: serving"  # printed once the startup layers are on the server (tests wait for it)


def _rgb255(c) -> tuple[int, int, int]:
    return tuple(int(round(float(x) * 255)) for x in c[:3])


def _legend_md(items: list[Item]) -> str:
    rows = []
    for it in items:
        for label, c in it.legend:
            r, g, b = _rgb255(c)
            rows.append(f'<span style="display:inline-block;width:0.9em;height:0.9em;background:rgb({r},{g},{b});'
                        f'border:1px solid #555;margin-right:0.4em"></span>{html.escape(label)}')
    return "<br/>".join(rows)


def _info_md(layer: Layer) -> str:
    def fmt(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        if isinstance(v, dict):
            return ", ".join(f"{k}: {fmt(x)}" for k, x in v.items())
        return html.escape(str(v))

    lines = [f"**{html.escape(layer.op or layer.kind)}**" + (f" · from {layer.origin}" if layer.origin else "")]
    lines += [f"- {html.escape(str(k))}: {fmt(v)}" for k, v in layer.info.items()]
    lines += [f"- _{html.escape(n)}_" for n in layer.notes]
    return "\n".join(lines)


class SceneServer:
    """Holds the viser server and the scene handles of each layer."""

    def __init__(self, scene: Scene, *, host: str = "127.0.0.1", port: int = 8080):
        import viser

        self.scene = scene
        self.server = viser.ViserServer(host=host, port=port, label="splatbridge view", verbose=False)
        self.handles: dict[str, list] = {}
        self.part_filters: dict[str, tuple[list, object]] = {}  # layer -> ([(part id, checkbox)], redraw)
        self.lock = threading.Lock()
        s = self.server
        s.scene.set_up_direction("+z" if scene.frame == "z_up" else "+y")
        self._place_camera()
        s.gui.configure_theme(titlebar_content=None, control_width="medium")
        s.gui.add_markdown(f"**splatbridge view** · {html.escape(scene.title)}", order=0)
        self.status = s.gui.add_markdown("", order=1)
        for i, layer in enumerate(scene.layers):
            self._add_layer_gui(layer, order=10 + i)

    @property
    def port(self) -> int:
        return self.server.get_port()

    def _place_camera(self) -> None:
        bb = self.scene.bbox
        if bb is None:
            return
        c = (bb[0] + bb[1]) / 2
        d = max(self.scene.diagonal, 1e-6)
        up = np.array([0, 0, 1.0]) if self.scene.frame == "z_up" else np.array([0, 1.0, 0])
        e1 = np.array([1.0, 0, 0]) if self.scene.frame == "z_up" else np.array([0, 0, 1.0])
        e2 = np.cross(up, e1)
        cams = self.scene.camera_centres
        dist, direction = 1.1 * d, None
        if cams is not None and len(cams):
            rel = cams - c
            r = np.linalg.norm(rel, axis=1)
            dist = max(dist, 1.6 * float(r.max()))  # outside the ring of frustums
            unit = rel / np.maximum(r[:, None], 1e-12)
            # 35 degrees up, at the azimuth farthest (in angle) from every camera: no frustum blocks the view
            cands = [np.cos(0.6) * (np.cos(a) * e1 + np.sin(a) * e2) + np.sin(0.6) * up
                     for a in np.linspace(0, 2 * np.pi, 24, endpoint=False)]
            direction = max(cands, key=lambda v: float(np.min(np.arccos(np.clip(unit @ v, -1, 1)))))
        if direction is None:
            direction = np.cos(0.6) * (0.6 * e1 - 0.8 * e2) + np.sin(0.6) * up
        eye = c + dist * direction
        cam = self.server.initial_camera
        cam.position = tuple(eye)
        cam.look_at = tuple(c)
        cam.near = d * 1e-3
        cam.far = dist * 100.0

    # -- GUI
    def _add_layer_gui(self, layer: Layer, order: float) -> None:
        gui = self.server.gui
        with gui.add_folder(layer.name, expand_by_default=layer.visible, order=order):
            if layer.build is None:
                gui.add_markdown(_info_md(layer))
                return
            box = gui.add_checkbox("show", initial_value=layer.visible)
            legend = gui.add_markdown("")
            info = gui.add_markdown(_info_md(layer))
            parts = None
            if layer.kind == "gaussians":
                parts = gui.add_folder("part filter", expand_by_default=False)

            def refresh(_=None, layer=layer, box=box, legend=legend, info=info, parts=parts):
                self.set_visible(layer, box.value)
                legend.content = _legend_md(layer.items()) if box.value else ""
                info.content = _info_md(layer)
                if parts is not None and box.value and not getattr(parts, "_filled", False):
                    self._fill_part_filter(layer, parts)

            box.on_update(refresh)
            layer._gui_refresh = refresh  # called once at startup for visible layers

    def _fill_part_filter(self, layer: Layer, folder) -> None:
        folder._filled = True
        item = layer.items()[0]
        names = item.data["part_names"]
        counts = np.bincount(item.data["part_id"], minlength=len(names))
        boxes = []
        with folder:
            for p, n in enumerate(names):
                if counts[p]:
                    boxes.append((p, self.server.gui.add_checkbox(f"{n} ({counts[p]})", initial_value=True)))

        def apply(_=None):
            keep = np.isin(item.data["part_id"], [p for p, b in boxes if b.value])
            self._draw(layer, item, keep)

        for _, b in boxes:
            b.on_update(apply)
        self.part_filters[layer.name] = (boxes, apply)

    # -- scene
    def set_visible(self, layer: Layer, on: bool) -> None:
        with self.lock:
            if on and layer.name not in self.handles:
                t = time.perf_counter()
                self.handles[layer.name] = []
                for it in layer.items():
                    self._draw(layer, it)
                self.status.content = f"_{layer.name}: drawn in {time.perf_counter() - t:.2f} s_"
            for h in self.handles.get(layer.name, []):
                h.visible = on

    def _draw(self, layer: Layer, it: Item, keep: np.ndarray | None = None) -> None:
        sc = self.server.scene
        name = "/" + it.name.lstrip("/")
        d = it.data
        if it.kind == "splats":
            sel = slice(None) if keep is None else keep
            old = [h for h in self.handles[layer.name] if getattr(h, "name", None) == name]
            for h in old:
                h.remove()
                self.handles[layer.name].remove(h)
            h = sc.add_gaussian_splats(name, centers=d["centers"][sel], covariances=d["covariances"][sel],
                                       rgbs=d["rgbs"][sel], opacities=d["opacities"][sel])
        elif it.kind == "mesh" and "vertex_rgb" in d:
            import trimesh

            rgba = np.concatenate([d["vertex_rgb"], np.ones((len(d["vertex_rgb"]), 1))], 1)
            tm = trimesh.Trimesh(d["vertices"], d["faces"], vertex_colors=(rgba * 255).astype(np.uint8), process=False)
            h = sc.add_mesh_trimesh(name, tm)
        elif it.kind == "mesh":
            h = sc.add_mesh_simple(name, d["vertices"], d["faces"], color=_rgb255(d["color"]), side="double")
        elif it.kind == "points":
            h = sc.add_point_cloud(name, d["points"], colors=_rgb255(d["color"]), point_size=d["point_size"],
                                   point_shape="circle")
        elif it.kind == "frustums":
            from viser.transforms import SO3

            hs = []
            for i, v in enumerate(d["views"]):
                hs.append(sc.add_camera_frustum(f"{name}/{i:03d}", fov=v["fov"], aspect=v["aspect"], scale=d["scale"],
                                                thickness=d["scale"] * 0.02, image=v["image"],
                                                color=HELD_OUT_RGB if v["held_out"] else TRAIN_RGB,
                                                wxyz=SO3.from_matrix(v["R"]).wxyz, position=v["t"]))
            self.handles[layer.name] += hs
            return
        elif it.kind == "glb":
            h = sc.add_glb(name, d["glb"])
        else:  # pragma: no cover - scene.py makes only the kinds above
            return
        self.handles[layer.name].append(h)

    def show_startup_layers(self) -> None:
        for layer in self.scene.layers:
            if layer.visible and layer.build is not None:
                layer._gui_refresh()

    def stop(self) -> None:
        self.server.stop()
