"""The cloth: a 2D pymunk mass-spring model with table friction, a picker and layers (section IV-A).

The paper simulates with SoftGym on NVIDIA FleX. Here the cloth is a 2.5D model that installs with pip:

- On the table, every particle is a pymunk body. Links are SlideJoints with min = 0: hard in tension,
  free in compression, so the cloth buckles instead of pushing. Table friction is a PivotJoint to the
  static body with max_bias = 0 and max_force = mu m g (the top-down friction of the pymunk docs' tank
  example).
- The picker grabs the particle nearest to the pick point (as SoftGym's does; the topmost layer wins
  a tie), lifts it and carries it along a lift-and-place path, releases it, and the cloth settles.
- A top view cannot show a flap swinging through the air, so the lifted flap is modelled as what it
  is in 3D: a rotation about its fold line (the "hinge model"). The fold line is the perpendicular
  bisector of the grasped particle and the place point; the flap is the part of the cloth connected to
  the grasped particle on its side of that line. Its angle follows the picker's height and distance
  from the line along the path, so a robot path (primitives.py) drives the cloth as the robot moves.
  When the line does not cut the cloth, or the part on the pick side is clearly the larger part
  (friction holds the smaller part, the picker pulls the larger one: more than MAX_FLAP_RATIO times
  the rest, counting particles farther than half a grid spacing from the line so that a fold in half
  stays a fold under a millimetre of error), or the flap would land off the table, nothing folds
  over: the picker drags the cloth through pymunk (friction and tension-only links).
- After a fold, the flap lies on top: every particle carries a layer index, the renderer draws the
  top layer last and the depth image sees it; a flipped flap shows the cloth's back colour.
Self-collision is not modelled.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pymunk
import pymunk.batch

from t2f_lite.sim import garments as G
from t2f_lite.sim.camera import TABLE_HALF_M
from t2f_lite.sim.metrics import fold_line

THICKNESS_M = 0.004  # height of one cloth layer
PARTICLE_MASS = 0.002  # kg
FRICTION_MU = 0.5
GRAVITY = 9.81
DT = 1.0 / 120.0
LIFT_HEIGHT_M = 0.1
GRASP_RADIUS_M = 0.03  # a pick farther than this from every particle misses the cloth
MAX_FLAP_RATIO = 1.25  # a flap up to this much larger than the rest folds over; a larger one drags


@dataclass
class Cloth:
    """The state of one garment on the table.

    pos: (N, 2) world xy of every particle (metres); layer: (N,) int, 0 on the table;
    rest: (N, 2) particle positions in the garment frame; links (L, 2), rest_len (L,);
    faces (F, 3); keypoints: name -> particle index; angle, shift: the initial pose.
    The pymunk space is built on first use and loaded from pos at every action (see _space).
    """

    kind: str
    seed: int
    pos: np.ndarray
    layer: np.ndarray
    rest: np.ndarray
    links: np.ndarray
    link_kind: np.ndarray
    rest_len: np.ndarray
    faces: np.ndarray
    keypoints: dict
    angle: float
    shift: np.ndarray
    size: dict
    history: list = field(default_factory=list)
    _space: object = field(default=None, repr=False, compare=False)

    @property
    def n_particles(self) -> int:
        return len(self.pos)

    @property
    def height(self) -> np.ndarray:
        """(N,) particle heights above the table (metres), from their layers."""
        return (self.layer + 0.5) * THICKNESS_M


def make_garment(kind: str, seed: int = 0, *, angle_deg: float | None = None,
                 shift: tuple[float, float] | None = None, size: dict | None = None) -> Cloth:
    """A flat garment at a random initial pose drawn from `seed` (rotation, translation, size).

    kind: one of towel / tshirt / trousers. angle_deg, shift, size override the random draw
    (size keys: towel side; tshirt width, length, sleeve; trousers width, length).
    The same seed always gives the same cloth, bit for bit.
    """
    G.check_kind(kind)
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    rng = np.random.default_rng([int(seed), G.GARMENT_KINDS.index(kind)])
    dims = G.sample_size(kind, rng)
    angle, offset = G.garment_pose(kind, rng)
    if size is not None:
        bad = set(size) - set(dims)
        if bad:
            raise ValueError(f"unknown size keys {sorted(bad)} for {kind}; allowed: {sorted(dims)}")
        for k, v in size.items():
            lo, hi = G.SIZE_BOUNDS[kind][k]
            if not (np.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{kind} {k} must lie in [{lo}, {hi}] m, got {v}")
        dims.update({k: float(v) for k, v in size.items()})
    if angle_deg is not None:
        if not np.isfinite(angle_deg):
            raise ValueError("angle_deg must be finite")
        angle = float(np.deg2rad(angle_deg))
    if shift is not None:
        offset = _check_xy(shift, "shift", limit=0.1)
    spec = G.build_garment(kind, dims)
    pos = spec.rest @ G.rotation(angle).T + offset
    rest_len = np.linalg.norm(spec.rest[spec.links[:, 0]] - spec.rest[spec.links[:, 1]], axis=1)
    return Cloth(kind=kind, seed=int(seed), pos=pos, layer=np.zeros(len(pos), dtype=np.int64),
                 rest=spec.rest, links=spec.links, link_kind=spec.link_kind, rest_len=rest_len,
                 faces=spec.faces, keypoints=dict(spec.keypoints), angle=angle,
                 shift=np.asarray(offset, dtype=np.float64), size=dims)


def particle_positions(cloth: Cloth) -> np.ndarray:
    """(N, 2) world xy of the cloth's particles (a copy)."""
    return cloth.pos.copy()


def keypoint_xy(cloth: Cloth, name: str) -> np.ndarray:
    """World xy (2,) of a named keypoint; unknown names raise a ValueError listing the known ones."""
    if name not in cloth.keypoints:
        raise ValueError(f"unknown part {name!r} of a {cloth.kind}; "
                         f"known parts: {', '.join(sorted(cloth.keypoints))}")
    return cloth.pos[cloth.keypoints[name]].copy()


def copy_cloth(cloth: Cloth) -> Cloth:
    """An independent copy of the state."""
    return Cloth(kind=cloth.kind, seed=cloth.seed, pos=cloth.pos.copy(), layer=cloth.layer.copy(),
                 rest=cloth.rest, links=cloth.links, link_kind=cloth.link_kind,
                 rest_len=cloth.rest_len, faces=cloth.faces, keypoints=dict(cloth.keypoints),
                 angle=cloth.angle, shift=cloth.shift.copy(), size=dict(cloth.size),
                 history=list(cloth.history))


def _check_xy(xy, name: str, limit: float = TABLE_HALF_M) -> np.ndarray:
    a = np.asarray(xy, dtype=np.float64).reshape(-1)
    if a.shape != (2,):
        raise ValueError(f"{name} must be an (x, y) point in metres, got shape {np.shape(xy)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    if np.any(np.abs(a) > limit):
        raise ValueError(f"{name} {a.round(3).tolist()} is off the table: |x| and |y| must be "
                         f"<= {limit} m (the table centre is the origin)")
    return a


# --- pymunk ---------------------------------------------------------------------------------------

_BODY_FIELDS = pymunk.batch.BodyFields.POSITION | pymunk.batch.BodyFields.VELOCITY


def _space(cloth: Cloth) -> pymunk.Space:
    """The cloth's pymunk space: bodies, tension-only links, table friction; built on first use.

    Each cloth owns its space: pymunk warm-starts its solver from the impulses of the last step, so a
    space shared between cloths would make one cloth's future depend on another's past. A copy of a
    cloth (copy_cloth) starts a fresh space.
    """
    if cloth._space is None:
        cloth._space = _build_space(cloth)
    return cloth._space


def _build_space(cloth: Cloth) -> pymunk.Space:
    space = pymunk.Space()
    space.iterations = 10
    space.damping = 0.2  # per second: air drag
    bodies, friction, links = [], [], []
    for p in cloth.pos:
        b = pymunk.Body(PARTICLE_MASS, float("inf"))
        b.position = (float(p[0]), float(p[1]))
        space.add(b)
        f = pymunk.PivotJoint(b, space.static_body, (0, 0), (0, 0))
        f.max_bias = 0.0
        f.max_force = FRICTION_MU * PARTICLE_MASS * GRAVITY
        space.add(f)
        bodies.append(b)
        friction.append(f)
    for (i, j), r in zip(cloth.links, cloth.rest_len):
        link = pymunk.SlideJoint(bodies[i], bodies[j], (0, 0), (0, 0), 0.0, float(r))
        space.add(link)
        links.append(link)
    space._t2f = {"bodies": bodies, "friction": friction, "links": links,
                  "rest_len": cloth.rest_len, "index": {b.id: k for k, b in enumerate(bodies)}}
    return space


def _native_order(space: pymunk.Space) -> tuple[np.ndarray, np.ndarray]:
    """Body ids in pymunk's native order and the particle index of each (-1: not a particle).

    Cached while no body is added or removed.
    """
    cached = space._t2f.get("order")
    if cached is not None and cached[0] == len(space.bodies):
        return cached[1], cached[2]
    buf = pymunk.batch.Buffer()
    pymunk.batch.get_space_bodies(space, pymunk.batch.BodyFields.BODY_ID, buf)
    ids = np.frombuffer(buf.int_buf(), dtype=np.int64).copy()
    index = space._t2f["index"]
    order = np.array([index.get(int(i), -1) for i in ids])
    space._t2f["order"] = (len(space.bodies), ids, order)
    space._t2f["others"] = None
    return ids, order


def _write_state(cloth: Cloth) -> None:
    """Load the cloth's positions (at rest: zero velocities) into its pymunk space."""
    space = _space(cloth)
    ids, order = _native_order(space)
    rec = np.zeros((len(order), 4))
    ok = order >= 0
    rec[ok, :2] = cloth.pos[order[ok]]
    if not ok.all():  # other bodies (the static body, a picker mount) keep their state
        others = space._t2f.get("others")
        if others is None or len(others) != int((~ok).sum()):
            everyone = {b.id: b for b in [*space.bodies, space.static_body]}
            others = [everyone[int(ids[k])] for k in np.flatnonzero(~ok)]
            space._t2f["others"] = others
        for k, b in zip(np.flatnonzero(~ok), others):
            rec[k] = [b.position.x, b.position.y, b.velocity.x, b.velocity.y]
    buf = pymunk.batch.Buffer()
    buf.set_float_buf(np.ascontiguousarray(rec).ravel())
    pymunk.batch.set_space_bodies(space, _BODY_FIELDS, buf)


def _read_state(cloth: Cloth) -> tuple[np.ndarray, np.ndarray]:
    space = _space(cloth)
    _, order = _native_order(space)
    buf = pymunk.batch.Buffer()
    pymunk.batch.get_space_bodies(space, _BODY_FIELDS, buf)
    a = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, 4)
    ok = order >= 0
    pos, vel = np.empty_like(cloth.pos), np.empty_like(cloth.pos)
    pos[order[ok]], vel[order[ok]] = a[ok, :2], a[ok, 2:]
    return pos, vel


def _set_friction(cloth: Cloth, on: np.ndarray) -> None:
    """Table friction on (mu m g) or off (a held particle) per particle; only changes are written."""
    space = _space(cloth)
    full = FRICTION_MU * PARTICLE_MASS * GRAVITY
    current = space._t2f.setdefault("friction_on", np.ones(cloth.n_particles, dtype=bool))
    for k in np.flatnonzero(current != on):
        space._t2f["friction"][k].max_force = full if on[k] else 0.0
    current[:] = on


MAX_SETTLE_STEPS = 10_000  # 10 000 * DT of simulated time; more is a mistake, not a longer settle


def _check_steps(steps: int, name: str = "steps") -> int:
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) \
            or not 0 <= steps <= MAX_SETTLE_STEPS:
        raise ValueError(f"{name} must be an integer in [0, {MAX_SETTLE_STEPS}] simulation steps, "
                         f"got {steps!r}")
    return int(steps)


def settle(cloth: Cloth, steps: int = 10) -> Cloth:
    """Let the cloth come to rest on the table under friction and its tension-only links.

    steps: an integer in [0, MAX_SETTLE_STEPS]. pymunk's solver resolves the links a fixed number of
    iterations per step, so a strain-limiting pass (limit_strain) ends the settle: no link stays
    longer than 5 % over its rest length.
    """
    steps = _check_steps(steps)
    _write_state(cloth)
    space = _space(cloth)
    _set_friction(cloth, np.ones(cloth.n_particles, dtype=bool))
    for _ in range(steps):
        space.step(DT)
    cloth.pos, _ = _read_state(cloth)
    limit_strain(cloth, max_strain=1.05)
    return cloth


# --- the picker -----------------------------------------------------------------------------------

def grasp_particle(cloth: Cloth, pick_xy: np.ndarray) -> tuple[int, float]:
    """The particle the picker grabs: the nearest one, the topmost layer winning near-ties.

    Returns (index, distance in metres).
    """
    d = np.linalg.norm(cloth.pos - pick_xy, axis=1)
    # within 5 mm of the nearest, prefer the top layer (what a gripper closing from above touches)
    near = d <= d.min() + 0.005
    cand = np.flatnonzero(near)
    best = cand[np.lexsort((d[cand], -cloth.layer[cand]))[0]]
    return int(best), float(d[best])


def _neighbours(cloth: Cloth) -> list[np.ndarray]:
    """Adjacency lists over every link (structural, shear and bending)."""
    n = cloth.n_particles
    lk = cloth.links
    both = np.concatenate([lk, lk[:, ::-1]])
    order = np.argsort(both[:, 0], kind="stable")
    both = both[order]
    starts = np.searchsorted(both[:, 0], np.arange(n + 1))
    return [both[starts[i]:starts[i + 1], 1] for i in range(n)]


PINCH_RADIUS_M = 0.012  # the gripper closes on every layer stacked within this of the grasp


def flap_particles(cloth: Cloth, grasped: int, place_xy: np.ndarray) -> np.ndarray:
    """Boolean (N,) mask of the flap: the cloth on the grasped particle's side of the fold line that
    is linked to what the gripper holds. The gripper pinches the whole stack under it (every layer
    within PINCH_RADIUS_M of the grasped particle), so a folded part is lifted with the layer below.
    """
    c, d = fold_line(cloth.pos[grasped], place_xy)
    normal = np.array([d[1], -d[0]])
    side = (cloth.pos - c) @ normal
    side *= np.sign(side[grasped])
    allowed = side > 1e-6  # particles on the line itself stay where they are
    held = np.linalg.norm(cloth.pos - cloth.pos[grasped], axis=1) <= PINCH_RADIUS_M
    nbrs = _neighbours(cloth)
    flap = np.zeros(cloth.n_particles, dtype=bool)
    stack = [int(i) for i in np.flatnonzero(held & allowed)] + [grasped]
    flap[stack] = True
    while stack:
        i = stack.pop()
        for j in nbrs[i]:
            if allowed[j] and not flap[j]:
                flap[j] = True
                stack.append(j)
    return flap


def default_path(pick_xy: np.ndarray, place_xy: np.ndarray, n: int = 24,
                 height: float = LIFT_HEIGHT_M) -> np.ndarray:
    """The default lift-and-place path (n, 3): an arc from pick to place peaking at `height`."""
    s = np.linspace(0.0, 1.0, n)
    xy = pick_xy[None] + s[:, None] * (place_xy - pick_xy)[None]
    z = height * np.sin(np.pi * s)
    return np.concatenate([xy, z[:, None]], 1)


def pick_place(cloth: Cloth, pick_xy, place_xy=None, *, path: np.ndarray | None = None,
               height: float = LIFT_HEIGHT_M, settle_steps: int = 10,
               return_frames: bool = False) -> dict:
    """Grasp the particle nearest pick_xy, carry it along a lift-and-place path, release, settle.

    pick_xy, place_xy: world metres. path: optional (K, 3) world gripper positions from grasp to
    release (e.g. a UR5 tool path); its last point's xy is the place point. Modifies `cloth` in place.
    Returns what happened: {"grasped": bool, "particle": index or None, "grasp_dist_m", "mode":
    "fold" | "drag" | "miss", "n_flap": int, "pick_xy", "place_xy"}, and with return_frames a list
    "frames" of (N, 3) particle positions along the path (for animations). A pick that misses the
    cloth (farther than GRASP_RADIUS_M from every particle) is a reported no-op.
    """
    pick = _check_xy(pick_xy, "pick point")
    _check_steps(settle_steps, "settle_steps")
    if path is not None:
        path = np.asarray(path, dtype=np.float64)
        if path.ndim != 2 or path.shape[1] != 3 or len(path) < 2:
            raise ValueError(f"path must be (K >= 2, 3) world xyz points, got shape {path.shape}")
        if not np.all(np.isfinite(path)):
            raise ValueError("path contains NaN or infinite points")
        for k in (0, -1):
            _check_xy(path[k, :2], "path end point")
        place = path[-1, :2].copy()
    else:
        if place_xy is None:
            raise ValueError("pick_place needs a place point or a path")
        place = _check_xy(place_xy, "place point")
        if not (np.isfinite(height) and 0.0 <= height <= 0.5):
            raise ValueError(f"height must lie in [0, 0.5] m, got {height}")
    mode, idx, dist, flap = _plan_action(cloth, pick, place)
    out = {"grasped": False, "particle": None, "grasp_dist_m": dist, "mode": "miss", "n_flap": 0,
           "pick_xy": pick.tolist(), "place_xy": place.tolist()}
    if mode == "miss":
        cloth.history.append(out)
        return out
    out.update(grasped=True, particle=idx)
    if path is None:
        path = default_path(cloth.pos[idx].copy(), place, height=height)
    if flap is None:                        # the place point is the grasped particle: nothing moves
        out["mode"] = "drag"
        cloth.history.append(out)
        return out
    if mode == "drag":
        out.update(mode="drag", n_flap=0)
        _drag(cloth, idx, path)
    else:
        out.update(mode="fold", n_flap=int(flap.sum()))
        if return_frames:
            out["frames"] = hinge_frames(cloth, idx, flap, place, path)
        _fold(cloth, idx, flap, place)
    settle(cloth, settle_steps)
    cloth.history.append({k: v for k, v in out.items() if k != "frames"})
    return out


def is_covered(cloth: Cloth, particle: int) -> bool:
    """True when cloth of a higher layer lies within PINCH_RADIUS_M of the particle, so that the
    camera above sees that layer there, not the particle (a part under a fold)."""
    near = np.linalg.norm(cloth.pos - cloth.pos[particle], axis=1) <= PINCH_RADIUS_M
    return bool((cloth.layer[near] > cloth.layer[particle]).any())


def _plan_action(cloth: Cloth, pick: np.ndarray, place: np.ndarray
                 ) -> tuple[str, int, float, np.ndarray | None]:
    """What pick_place will do, decided before anything moves: (mode "miss" | "drag" | "fold", the
    grasped particle, its distance from the pick point, the flap mask or None when the place point
    is the grasped particle itself)."""
    idx, dist = grasp_particle(cloth, pick)
    if dist > GRASP_RADIUS_M:
        return "miss", idx, dist, None
    if np.linalg.norm(place - cloth.pos[idx]) < 1e-4:
        return "drag", idx, dist, None
    flap = flap_particles(cloth, idx, place)
    if _flap_too_large(cloth, idx, flap, place) or not _lands_on_table(cloth, idx, flap, place):
        return "drag", idx, dist, flap
    return "fold", idx, dist, flap


def action_mode(cloth: Cloth, pick_xy, place_xy) -> str:
    """Whether pick_place(cloth, pick_xy, place_xy) would fold, drag or miss, without moving the
    cloth (the hinge model's rules of the module docstring)."""
    return _plan_action(cloth, _check_xy(pick_xy, "pick point"), _check_xy(place_xy, "place point"))[0]


def _reflected(cloth: Cloth, idx: int, flap: np.ndarray, place: np.ndarray) -> np.ndarray:
    c, d = fold_line(cloth.pos[idx], place)
    rel = cloth.pos[flap] - c
    along = rel @ d
    return c + 2.0 * along[:, None] * d[None, :] - rel


def _flap_too_large(cloth: Cloth, idx: int, flap: np.ndarray, place: np.ndarray) -> bool:
    c, d = fold_line(cloth.pos[idx], place)
    dist = np.abs((cloth.pos - c) @ np.array([d[1], -d[0]]))
    far = dist > 0.5 * G.SPACING_M
    n_flap, n_rest = int((flap & far).sum()), int((~flap & far).sum())
    return n_rest == 0 or n_flap > MAX_FLAP_RATIO * n_rest


def _lands_on_table(cloth: Cloth, idx: int, flap: np.ndarray, place: np.ndarray) -> bool:
    return bool(np.all(np.abs(_reflected(cloth, idx, flap, place)) <= TABLE_HALF_M))


def _fold(cloth: Cloth, idx: int, flap: np.ndarray, place: np.ndarray) -> None:
    """Hinge model: the flap rotates by pi about the fold line and lands on top, reflected."""
    cloth.pos[flap] = _reflected(cloth, idx, flap, place)
    # the stack of the flap flips over: its top layer lands at the bottom of the new stack
    base = int(cloth.layer[~flap].max()) + 1 if (~flap).any() else 0
    top = int(cloth.layer[flap].max())
    cloth.layer[flap] = base + (top - cloth.layer[flap])


def _drag(cloth: Cloth, idx: int, path: np.ndarray) -> None:
    """Pull the grasped particle along the path; pymunk drags the rest over the table."""
    _write_state(cloth)
    space = _space(cloth)
    bodies = space._t2f["bodies"]
    held = np.ones(cloth.n_particles, dtype=bool)
    held[idx] = False
    _set_friction(cloth, held)
    grip = bodies[idx]
    mount = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
    mount.position = tuple(cloth.pos[idx])
    joint = pymunk.PivotJoint(mount, grip, (0, 0), (0, 0))
    space.add(mount, joint)
    speed, dt = 1.0, 2 * DT  # m/s along the table; the drag needs no finer steps than this
    xy = path[:, :2]
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    total = float(seg.sum())
    steps = max(int(np.ceil(total / (speed * dt))), 1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    for k in range(1, steps + 1):
        s = total * k / steps
        target = np.array([np.interp(s, cum, xy[:, 0]), np.interp(s, cum, xy[:, 1])])
        mount.velocity = tuple((target - np.array(mount.position)) / dt)
        space.step(dt)
    mount.velocity = (0, 0)
    space.remove(joint, mount)
    cloth.pos, _ = _read_state(cloth)
    cloth.pos[idx] = xy[-1]
    long_range_attach(cloth, idx)
    limit_strain(cloth, pinned=idx)
    _write_state(cloth)


def long_range_attach(cloth: Cloth, pinned: int) -> None:
    """Long-range attachments (Kim, Chentanez and Mueller 2012): no particle may be farther from the
    held particle than it is in the rest shape, which removes a drag's global stretch in one pass."""
    radius = np.linalg.norm(cloth.rest - cloth.rest[pinned], axis=1)
    d = cloth.pos - cloth.pos[pinned]
    dist = np.linalg.norm(d, axis=1)
    far = dist > radius
    cloth.pos[far] = cloth.pos[pinned] + d[far] * (radius[far] / dist[far])[:, None]


def limit_strain(cloth: Cloth, pinned: int | None = None, max_strain: float = 1.08,
                 iterations: int = 400) -> None:
    """Strain limiting (Provot 1995): shorten links stretched past max_strain x rest length.

    The pymunk solver runs a fixed number of iterations per step, so a fast drag can leave links
    longer than they may be; this projects them back (Jacobi passes, the pinned particle held by the
    picker does not move), which is what an inextensible cloth does.
    """
    i, j = cloth.links[:, 0], cloth.links[:, 1]
    w = np.ones(cloth.n_particles)
    if pinned is not None:
        w[pinned] = 0.0
    lim = cloth.rest_len * max_strain
    for _ in range(iterations):
        d = cloth.pos[j] - cloth.pos[i]
        length = np.linalg.norm(d, axis=1)
        over = length > lim
        if not over.any():
            break
        wi, wj = w[i[over]], w[j[over]]
        wsum = np.maximum(wi + wj, 1e-12)
        corr = ((length[over] - cloth.rest_len[over]) / np.maximum(length[over], 1e-12))[:, None] * d[over]
        n = cloth.n_particles
        io, jo = i[over], j[over]
        ci, cj = corr * (wi / wsum)[:, None], -corr * (wj / wsum)[:, None]
        delta = np.stack([np.bincount(io, ci[:, k], n) + np.bincount(jo, cj[:, k], n)
                          for k in (0, 1)], 1)
        count = np.bincount(io, minlength=n) + np.bincount(jo, minlength=n)
        cloth.pos += delta / np.maximum(count, 1)[:, None]


def hinge_frames(cloth: Cloth, idx: int, flap: np.ndarray, place: np.ndarray,
                 path: np.ndarray) -> list[np.ndarray]:
    """(N, 3) particle positions while the flap swings over, one per path point.

    The flap's angle theta about the fold line follows the gripper: theta = atan2(z, s), s the
    gripper's signed distance from the line (positive on the pick side), so the swing goes from 0 at
    the grasp to pi at the release. Call before the fold is applied (cloth still unfolded).
    """
    c, d = fold_line(cloth.pos[idx], place)
    normal = np.array([d[1], -d[0]])
    if (cloth.pos[idx] - c) @ normal < 0:
        normal = -normal
    rel = cloth.pos - c
    along, s = rel @ d, rel @ normal
    h = cloth.height
    frames = []
    for g in path:
        theta = float(np.clip(np.arctan2(g[2], (g[:2] - c) @ normal), 0.0, np.pi))
        p = np.concatenate([cloth.pos, h[:, None]], 1)
        fx = c + along[flap, None] * d + s[flap, None] * np.cos(theta) * normal
        p[flap, :2] = fx
        p[flap, 2] = h[flap] + s[flap] * np.sin(theta)
        frames.append(p)
    return frames
