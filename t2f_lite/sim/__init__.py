"""The cloth world: the stand-in for SoftGym on NVIDIA FleX (paper section IV-A; the metrics of IV-B).

Files:
    garments.py   garment outlines as particle grids, their links and named keypoints
    cloth.py      the pymunk mass-spring cloth, the picker, pick-and-place folds that layer the cloth
    camera.py     the overhead RGB-D camera: intrinsics, pose, world <-> pixel (section III-D)
    rendering.py  the observation o_t (section III-A): RGB-D image and the cloth's mask
    metrics.py    MPD, mask IoU, success within 1.25 cm, the analytic reflection of a fold (IV-B)

Entry points:
    make_garment(kind, seed) -> Cloth, pick_place(cloth, pick_xy, place_xy), particle_positions(cloth)
    (P, 2), render(cloth) -> (rgb, depth), cloth_mask(cloth), mpd(a, b), mask_iou(m1, m2),
    fold_target(points, pick_xy, place_xy)
"""
