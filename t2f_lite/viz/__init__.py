"""Pictures: OpenCV images and plots, videos, and the meshcat 3D scene (figures of every section).

Files:
    images.py   heatmap overlays, pick/place markers, strips, plots, PNG and VP9 WebM files, Jupyter display
    scene3d.py  the 3D view (meshcat): table, cloth mesh, UR5 posed by FK, camera frustum, animation

Entry points:
    images.show(img_or_list), images.overlay_heatmap(rgb, heat), images.write_png(path, img),
    images.write_video(path, frames, fps), scene3d.build_scene(q, cloth_positions),
    scene3d.static_html(vis, path)
"""
