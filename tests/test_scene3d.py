"""meshcat scene: build, animate, export static HTML, no server left behind."""
import numpy as np
import pytest

from t2f_lite.robot import primitives as pr
from t2f_lite.robot import ur5
from t2f_lite.viz import scene3d


def test_scene_static_html_and_cleanup(tmp_path):
    g = np.stack(np.meshgrid(np.linspace(-0.2, 0.2, 6), np.linspace(-0.2, 0.2, 6)), -1).reshape(-1, 2)
    faces = scene3d.grid_faces(6, 6)
    assert faces.shape == (50, 3)
    vis = scene3d.build_scene(cloth_positions=g, cloth_faces=faces, cloth_heights=np.zeros(36))
    proc = vis.window.server_proc
    try:
        tr = pr.pick_place_trajectory([0.2, 0.2, 0.0], [-0.2, 0.2, 0.0])
        n = scene3d.animate(vis, tr.q, [g, g + 0.01], faces, stride=10)
        assert n == len(range(0, len(tr), 10))
        html = scene3d.static_html(vis, tmp_path / "scene.html")
        assert (tmp_path / "scene.html").read_text() == html
        assert len(html) > 100_000 and "<html" in html.lower()
        inline = scene3d.show_inline(vis)
        assert "srcdoc=" in inline.data
    finally:
        scene3d.close(vis)
    assert proc.poll() is not None  # the zmq server subprocess is gone
    assert vis not in scene3d._OPEN


def test_robot_visuals_and_errors():
    vis_list = scene3d.robot_visuals()
    links = {v[0] for v in vis_list}
    assert {"base_link", "link1", "link6", "flange"} <= links and len(vis_list) >= 12
    poses = scene3d.robot_link_poses(np.zeros(6))
    assert set(poses) == set(ur5.LINK_NAMES)
    with pytest.raises(ValueError, match="faces"):
        scene3d._check_faces(np.array([[0, 1, 9]]), 3)
    with pytest.raises(ValueError, match="positions"):
        scene3d.cloth_vertices(np.zeros((5, 4)))


def _commands(html: str) -> list[dict]:
    """The viewer commands a static page replays (base64 msgpack data URLs, as meshcat writes them)."""
    import base64
    import re

    import umsgpack

    return [umsgpack.unpackb(base64.b64decode(b64))
            for b64 in re.findall(r'fetch\("data:application/octet-binary;base64,([^"]+)"\)', html)]


def test_the_page_opens_framed_on_the_arm_and_the_cloth():
    """build_scene stands the camera at VIEW_FROM_WORLD (meshcat's y-up camera frame: (x, y, z) ->
    (x, z, -y)), looking at the table centre; an animation shows its first cloth key frame only."""
    g = np.stack(np.meshgrid(np.linspace(-0.2, 0.2, 6), np.linspace(-0.2, 0.2, 6)), -1).reshape(-1, 2)
    vis = scene3d.build_scene()
    try:
        tr = pr.pick_place_trajectory([0.2, 0.2, 0.0], [-0.2, 0.2, 0.0])
        scene3d.animate(vis, tr.q, [g, g + 0.01, g + 0.02], scene3d.grid_faces(6, 6), stride=20)
        cmds = _commands(scene3d.static_html(vis))
    finally:
        scene3d.close(vis)
    eye = [c for c in cmds if c["type"] == "set_property" and c["path"] == "/Cameras/default/rotated/<object>"]
    assert len(eye) == 1 and eye[0]["property"] == "position"
    x, y, z = scene3d.VIEW_FROM_WORLD
    assert np.allclose(eye[0]["value"], [x, z, -y])
    # the view: 1-2.5 m from the table centre, from above it
    assert 1.0 < np.linalg.norm([x, y, z]) < 2.5 and z > 0.5
    shown = {c["path"]: c["value"] for c in cmds if c["type"] == "set_property" and c["property"] == "visible"}
    assert shown == {"/meshcat/cloth_anim/k0": True, "/meshcat/cloth_anim/k1": False, "/meshcat/cloth_anim/k2": False}
    with pytest.raises(ValueError, match="stand away"):
        scene3d.frame_view(None, eye=(0.0, 0.0, 0.0))
