"""The 3D view (meshcat): table, cloth mesh, UR5 links posed by FK, camera frustum, episode animation.

Paper section V-A shows the physical set-up (UR5, board, overhead camera); this is its picture in
t2f_lite. meshcat 0.3.2 notes: `Visualizer()` starts a zmq server subprocess; everything here works
without a browser (nothing is ever opened); `static_html(vis)` inlines the whole viewer (~1 MB) into
one file; `show_inline(vis)` embeds it as an iframe srcdoc, which also works on remote notebooks.
meshcat's own close() does not stop its server, so `close(vis)` terminates the process we started.
"""
from __future__ import annotations

import contextlib
import html
import io as _io
import os
import xml.etree.ElementTree as ET
from functools import lru_cache

import numpy as np
import torch

from t2f_lite import io
from t2f_lite.robot import pixel_to_3d, ur5
from t2f_lite.robot.primitives import home_q
from t2f_lite.sim import camera

_OPEN: list = []  # visualizers started here, so close_all() can stop their servers


def new_visualizer():
    """A meshcat Visualizer with its own zmq server subprocess (no browser); close it with close()."""
    import meshcat

    with contextlib.redirect_stdout(_io.StringIO()):  # it prints the viewer URL
        vis = meshcat.Visualizer()
    _OPEN.append(vis)
    return vis


def close(vis) -> None:
    """Stop the visualizer's zmq server subprocess and socket (meshcat 0.3.2's close() does not)."""
    win = vis.window
    proc = getattr(win, "server_proc", None)
    with contextlib.suppress(Exception):
        win.zmq_socket.close(linger=0)
    if proc is not None and proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except Exception:
            proc.kill()
            proc.wait(timeout=5)
    if proc is not None:
        for f in (proc.stdout, proc.stderr):
            with contextlib.suppress(Exception):
                f.close()
    if vis in _OPEN:
        _OPEN.remove(vis)


def close_all() -> None:
    """close() every visualizer this module started."""
    for vis in list(_OPEN):
        close(vis)


# ----------------------------------------------------------------------------------------------
# robot geometry from the URDF
# ----------------------------------------------------------------------------------------------
@lru_cache(maxsize=1)
def robot_visuals() -> tuple:
    """(link name, kind, size, T_link_visual (4, 4), rgba) of every <visual> in assets/ur5.urdf.

    kind "cylinder" (size = radius, length; URDF cylinders lie along z) or "box" (size = x, y, z).
    Parsed here because pytorch-kinematics keeps only the first visual of each link.
    """
    root = ET.fromstring(ur5.URDF_PATH.read_text())
    colors = {m.get("name"): [float(x) for x in m.find("color").get("rgba").split()]
              for m in root.findall("material") if m.find("color") is not None}
    out = []
    for link in root.findall("link"):
        for vis in link.findall("visual"):
            o = vis.find("origin")
            xyz = [float(x) for x in o.get("xyz", "0 0 0").split()] if o is not None else [0.0] * 3
            rpy = [float(x) for x in o.get("rpy", "0 0 0").split()] if o is not None else [0.0] * 3

            class _O:  # ur5._origin_matrix reads .xyz / .rpy
                pass

            oo = _O()
            oo.xyz, oo.rpy = xyz, rpy
            T = ur5._origin_matrix(oo)
            g = vis.find("geometry")[0]
            mat = vis.find("material")
            rgba = colors.get(mat.get("name") if mat is not None else "", [0.7, 0.7, 0.7, 1.0])
            if g.tag == "cylinder":
                out.append((link.get("name"), "cylinder", (float(g.get("radius")), float(g.get("length"))),
                            T, tuple(rgba)))
            elif g.tag == "box":
                out.append((link.get("name"), "box", tuple(float(x) for x in g.get("size").split()),
                            T, tuple(rgba)))
    return tuple(out)


_Z_TO_Y = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])  # three.js cylinders lie along y


def _color_int(rgba) -> int:
    r, g, b = (int(round(255 * c)) for c in rgba[:3])
    return (r << 16) + (g << 8) + b


def add_robot(vis, q: np.ndarray | None = None) -> None:
    """UR5 link geometry under vis["robot"], posed by FK of all links at q (6,) (default home)."""
    import meshcat.geometry as g

    for i, (link, kind, size, T, rgba) in enumerate(robot_visuals()):
        mat = g.MeshLambertMaterial(color=_color_int(rgba))
        node = vis["robot"][link][f"v{i}"]
        if kind == "cylinder":
            node.set_object(g.Cylinder(size[1], size[0]), mat)
            node.set_transform(T @ _Z_TO_Y)
        else:
            node.set_object(g.Box(list(size)), mat)
            node.set_transform(T)
    vis["robot"].set_transform(pixel_to_3d.base_to_world())
    pose_robot(vis, _default_q(q))


def _default_q(q):
    if q is None:
        return home_q()
    return ur5._as_q(q)[0].double().numpy()


def robot_link_poses(q: np.ndarray) -> dict[str, np.ndarray]:
    """{link name: T_base_link (4, 4)} for joint angles q (6,)."""
    F = ur5.link_frames(torch.as_tensor(np.asarray(q, dtype=np.float64)))[0].numpy()
    return {name: F[k] for k, name in enumerate(ur5.LINK_NAMES)}


def pose_robot(vis, q: np.ndarray) -> None:
    """Move the UR5 links in the scene to joint angles q (6,)."""
    for name, T in robot_link_poses(q).items():
        vis["robot"][name].set_transform(T)


# ----------------------------------------------------------------------------------------------
# table, cloth, camera
# ----------------------------------------------------------------------------------------------
def add_table(vis) -> None:
    """The table top: a 1.2 m square slab whose upper face is the plane z = 0."""
    import meshcat.geometry as g

    s = 2 * camera.TABLE_HALF_M
    vis["table"].set_object(g.Box([s, s, 0.02]), g.MeshLambertMaterial(color=0xC8B89A))
    T = np.eye(4)
    T[2, 3] = -0.0105
    vis["table"].set_transform(T)


def cloth_vertices(positions: np.ndarray, heights: np.ndarray | None = None) -> np.ndarray:
    """Particle positions (N, 2) (+ heights (N,)) or (N, 3) -> (N, 3) world vertices, 2 mm above z=0."""
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] not in (2, 3) or len(p) < 3:
        raise ValueError(f"cloth positions must be (N >= 3, 2) or (N, 3), got {p.shape}")
    if p.shape[1] == 2:
        h = np.zeros(len(p)) if heights is None else np.asarray(heights, dtype=np.float64).reshape(-1)
        if h.shape != (len(p),):
            raise ValueError(f"heights must have shape ({len(p)},), got {h.shape}")
        p = np.concatenate([p, h[:, None]], axis=1)
    if not np.isfinite(p).all():
        raise ValueError("cloth positions contain NaN or inf")
    return p + np.array([0.0, 0.0, 0.002])


def _check_faces(faces: np.ndarray, n: int) -> np.ndarray:
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"faces must be an integer array (F, 3), got {f.shape} {f.dtype}")
    if len(f) and (f.min() < 0 or f.max() >= n):
        raise ValueError(f"faces index vertices 0..{n - 1}, got range {f.min()}..{f.max()}")
    return f.astype(np.uint32)


def add_cloth(vis, positions: np.ndarray, faces: np.ndarray, heights: np.ndarray | None = None,
              name: str = "cloth", color: int = 0x3C78D8) -> None:
    """The cloth as a triangle mesh: vertices from particles (N, 2)/(N, 3), faces (F, 3)."""
    import meshcat.geometry as g

    v = cloth_vertices(positions, heights)
    f = _check_faces(faces, len(v))
    vis[name].set_object(g.TriangularMeshGeometry(v, f),
                         g.MeshLambertMaterial(color=color, side=2))  # side 2: both faces


def add_camera(vis, depth: float = 0.25) -> None:
    """The overhead camera's viewing frustum (lines from its centre to the image corners)."""
    import meshcat.geometry as g

    K = camera.intrinsics()
    n = camera.IMAGE_SIZE - 1
    corners = pixel_to_3d.pixel_to_camera([0, n, n, 0], [0, 0, n, n], [depth] * 4, K)
    c = np.zeros(3)
    seg = []
    for i in range(4):
        seg += [c, corners[i], corners[i], corners[(i + 1) % 4]]
    pts = pixel_to_3d.transform(camera.camera_to_world(), np.array(seg)).T.astype(np.float32)
    vis["camera"].set_object(g.LineSegments(g.PointsGeometry(pts),
                                            g.LineBasicMaterial(color=0x222222)))


# the viewer's opening view: from the front right, above the table, onto the cloth and the arm.
# meshcat 0.3.2's orbit controls always look at the world origin (the table centre), so the view is
# set by where the camera stands.
VIEW_FROM_WORLD = (0.85, -1.12, 0.95)


def frame_view(vis, eye=VIEW_FROM_WORLD) -> None:
    """Stand the viewer's camera at `eye` (world metres), looking at the table centre, so the page
    opens on the arm and the cloth. The camera object sits in meshcat's y-up camera frame
    (/Cameras/default/rotated): a world point (x, y, z) is (x, z, -y) there."""
    eye = np.asarray(eye, dtype=np.float64)
    if eye.shape != (3,) or not np.isfinite(eye).all():
        raise ValueError(f"the camera needs a finite 3D point, got {eye.tolist()}")
    if np.linalg.norm(eye) < 0.1:
        raise ValueError(f"the camera must stand away from the table centre it looks at, got {eye.tolist()}")
    vis["/Cameras/default/rotated/<object>"].set_property("position", [float(eye[0]), float(eye[2]), float(-eye[1])])


def build_scene(q: np.ndarray | None = None, cloth_positions: np.ndarray | None = None,
                cloth_faces: np.ndarray | None = None, cloth_heights: np.ndarray | None = None,
                vis=None):
    """A visualizer (started lazily unless given) with table, camera, UR5 at q, optional cloth, and
    the view framed on the arm and the cloth (frame_view)."""
    vis = new_visualizer() if vis is None else vis
    frame_view(vis)
    add_table(vis)
    add_camera(vis)
    add_robot(vis, q)
    if cloth_positions is not None:
        if cloth_faces is None:
            raise ValueError("a cloth needs its triangle faces (F, 3)")
        add_cloth(vis, cloth_positions, cloth_faces, cloth_heights)
    return vis


def animate(vis, q_traj: np.ndarray, cloth_states: list[np.ndarray] | None = None,
            cloth_faces: np.ndarray | None = None, fps: float = 25.0, stride: int = 2,
            max_cloth_keyframes: int = 12) -> int:
    """An episode animation: the UR5 follows q_traj (T, 6); cloth_states (S of (N, 2)/(N, 3))
    are shown as key-frame meshes spread evenly over the episode. Returns the number of frames."""
    import meshcat.animation as ma

    q = np.asarray(q_traj, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 6 or len(q) < 1 or not np.isfinite(q).all():
        raise ValueError(f"q_traj must be finite (T, 6), got {q.shape}")
    if not isinstance(stride, int) or stride < 1:
        raise ValueError(f"stride must be a positive integer, got {stride!r}")
    idx = np.arange(0, len(q), stride)
    anim = ma.Animation(default_framerate=fps)
    F = ur5.link_frames(torch.from_numpy(q[idx])).numpy()
    keys: list[int] = []
    if cloth_states:
        if cloth_faces is None:
            raise ValueError("cloth_states need cloth_faces (F, 3)")
        S = len(cloth_states)
        keys = sorted(set(np.linspace(0, S - 1, min(S, max_cloth_keyframes)).round().astype(int)))
        for j, s in enumerate(keys):
            add_cloth(vis, cloth_states[s], cloth_faces, name=f"cloth_anim/k{j}")
            # the page opens paused on frame 0: only the first key frame shows until it plays
            vis["cloth_anim"][f"k{j}"].set_property("visible", j == 0)
    for f in range(len(idx)):
        with anim.at_frame(vis, f) as frame:
            for k, name in enumerate(ur5.LINK_NAMES):
                frame["robot"][name].set_transform(F[f, k])
            if keys:
                # which key frame is visible at this time
                cur = int(round(f / max(1, len(idx) - 1) * (len(keys) - 1)))
                for j in range(len(keys)):
                    frame["cloth_anim"][f"k{j}"].set_property("visible", "boolean", j == cur)
    vis.set_animation(anim, play=False)
    return len(idx)


def static_html(vis, path: str | os.PathLike | None = None) -> str:
    """The scene as one self-contained HTML page (str); with `path`, also written atomically."""
    text = vis.static_html()
    if path is not None:
        io.write_text(path, text)
    return text


def show_inline(vis, height: int = 480):
    """Show the scene in a notebook cell as an iframe srcdoc (works on remote Jupyter / Colab)."""
    from IPython.display import HTML

    doc = html.escape(static_html(vis), quote=True)
    return HTML(f'<div style="height:{int(height)}px;width:100%">'
                f'<iframe srcdoc="{doc}" style="width:100%;height:100%;border:none"></iframe></div>')


def grid_faces(rows: int, cols: int) -> np.ndarray:
    """Triangle faces (2 (rows-1)(cols-1), 3) of a row-major rows x cols particle grid."""
    if rows < 2 or cols < 2:
        raise ValueError(f"a grid needs at least 2 x 2 particles, got {rows} x {cols}")
    i = np.arange(rows - 1)[:, None] * cols + np.arange(cols - 1)[None, :]
    i = i.reshape(-1)
    return np.concatenate([np.stack([i, i + 1, i + cols], 1), np.stack([i + 1, i + cols + 1, i + cols], 1)])

