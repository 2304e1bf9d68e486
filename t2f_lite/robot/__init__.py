"""The UR5 side: action translation and execution (paper sections III-D and V-A).

Files:
    ur5.py          the UR5 as a differentiable pytorch-kinematics chain: FK, Jacobian, IK
    pixel_to_3d.py  camera pixels + depth -> camera, world and robot-base points
    handeye.py      eye-to-hand calibration: the camera-to-base transform
    primitives.py   the motion primitives grasp, move-to-position, place as joint trajectories
    urscript.py     URScript export of a pick-and-place trajectory

Entry points:
    fk(q), jacobian(q), ik(target, q0), pixel_to_world(u, v, depth), pixel_to_base(u, v, depth),
    calibrate_handeye(T_base_tool, T_camera_marker), pick_place_trajectory(pick_xyz_world,
    place_xyz_world), to_urscript(traj)
"""
