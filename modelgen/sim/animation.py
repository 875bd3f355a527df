"""The mechanism of a run animated: a GIF and a self-contained HTML player.

The drawing comes from the model's own geometry, its bodies (the bodies form of
docs/model-format.md): each body is drawn from its joint to its centre of mass and to the
joints of the bodies it carries. Joints are not declared; a
body's joint is found as the point of the body that its own coordinate (:func:`own_coordinate`)
turns it about: the centre of curvature of its centre of mass's path, ``c + (d^2c/dq^2) /
|w|^2`` (``c`` the centre of mass, ``|w|`` the body's angular rate per unit of that coordinate,
1 for a point mass moved by an angle). A body turned about its own centre of mass (a reaction
wheel) is drawn as a disc with a spoke, a body that does not turn (a cart) as a box. Planar
models are drawn with gravity pointing down; spatial ones (a Furuta pendulum) projected
orthographically from an azimuth and an elevation about the gravity axis (:data:`VIEW`).
Models in the energies or equations form have no geometry: they are drawn from the points they
declare (``draw.points``, a chain in the file's order), and not animated without
(:func:`check_drawable`).

Frames are drawn with matplotlib's Agg canvas at :data:`FPS` frames per second of simulated
time (subsampled from the controller's ticks) and written with Pillow (which matplotlib
requires): the GIF, and an HTML page that holds every frame as an embedded PNG and a small
inline player (play, pause, a slider), with nothing fetched from the network.
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from html import escape
from pathlib import Path

import numpy as np
import sympy as sp
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle
from PIL import Image

from ..control.laws import periodic_coordinates
from ..control.reference import MODE_NAMES, Mode
from ..dynamics.mechanics import angular_jacobian, body_rotation
from ..files import write_file
from ..model.spec import Body
from ..pipeline import Built
from .plotting import Trace, input_unit

#: frames per second of simulated time (the GIF plays in real time)
FPS = 25
#: the default view of a spatial model: azimuth and elevation in degrees about the gravity axis
VIEW = (35.0, 20.0)
#: the frame's size in inches and its resolution
FRAME_SIZE = (4.8, 4.2)
FRAME_DPI = 70
#: colours of the GIF's palette (shared by every frame)
COLOURS = 64


@dataclass
class Part:
    """One body as drawn: its ``kind`` (``link``, ``wheel``, ``box`` or ``point``), its parent
    (the body that carries its joint, or None for one on the ground) and, as functions of the
    coordinates, its centre of mass and its joint (the centre of mass for a box or a point)."""

    name: str
    kind: str
    com: Callable[[np.ndarray], np.ndarray]
    joint: Callable[[np.ndarray], np.ndarray]
    parent: int | None = None
    spoke: Callable[[np.ndarray], np.ndarray] | None = None  # a wheel's: a unit vector in it
    radius: float = 0.0  # a wheel's (m)
    children: list[int] = field(default_factory=list)


def check_drawable(built: Built) -> None:
    """Raise ModelError unless ``built`` can be animated: its mechanics in the bodies form, or
    points declared to draw (``draw.points``)."""
    mech = built.spec.mechanics
    if mech.kind != "bodies" and not built.spec.draw:
        key = "kinetic" if mech.kind == "energies" else "mass_matrix"
        raise built.spec.source.error(
            key,
            f"cannot animate a model in the {mech.kind} form: it gives no geometry (declare "
            "the points to draw under draw.points, docs/model-format.md)",
        )


def point_parts(built: Built) -> list[Part]:
    """The declared ``draw.points`` as :class:`Part` s: a chain in the file's order, each point
    joined to the one before (the first on the ground when it does not move)."""
    out: list[Part] = []
    for k, exprs in enumerate(built.spec.draw.values()):
        at = _numeric(built, sp.Matrix(exprs))
        name = list(built.spec.draw)[k]
        if k == 0:
            out.append(Part(name, "link", at, at))
        else:
            out.append(Part(name, "link", at, out[k - 1].com, parent=k - 1))
    return out


def body_coordinates(body: Body, q: Sequence[sp.Symbol]) -> set[sp.Symbol]:
    """The coordinates the pose of ``body`` depends on."""
    exprs = [*body.com, *([body.angle] if body.angle is not None else [])]
    exprs += [a for _, a in body.rotation or ()]
    return set().union(*(sp.sympify(e).free_symbols for e in exprs)) & set(q)


def own_coordinate(bodies: Sequence[Body], k: int, q: Sequence[sp.Symbol]) -> sp.Symbol | None:
    """The coordinate of body ``k``'s own joint: of the coordinates that turn it (or, for a
    body that does not turn, move it), the one that moves the fewest bodies (the farthest from
    the ground); None for a fixed body."""
    b = bodies[k]
    turning = set()
    if b.angle is not None:
        turning = sp.sympify(b.angle).free_symbols & set(q)
    elif b.rotation:
        turning = set().union(*(sp.sympify(a).free_symbols for _, a in b.rotation)) & set(q)
    candidates = turning or body_coordinates(b, q)
    if not candidates:
        return None
    moved = {c: sum(c in body_coordinates(o, q) for o in bodies) for c in candidates}
    return min(sorted(candidates, key=str), key=lambda c: moved[c])


def _numeric(
    built: Built, expr: sp.MatrixBase | Sequence[sp.Expr]
) -> Callable[[np.ndarray], np.ndarray]:
    """``expr`` (a matrix or a list) with the parameters' values, as a function of q."""
    dm = built.derived
    m = sp.Matrix(expr) if not isinstance(expr, sp.MatrixBase) else expr
    f = sp.lambdify([list(dm.q)], dm.numeric(m), "numpy")

    def call(qv: np.ndarray) -> np.ndarray:
        a = np.asarray(f(qv), dtype=float).reshape(m.shape)
        return a[:, 0] if m.shape[1] == 1 else a

    return call


def _joint(built: Built, body: Body, j: sp.Symbol | None) -> Callable[[np.ndarray], np.ndarray]:
    """The joint of ``body`` about its own coordinate ``j``: the centre of curvature of its
    centre of mass's path, ``c + (d^2c/dq^2) / |w|^2`` (``|w|`` its angular rate per unit of
    ``j``: 1 for a point mass). Only ``|w|`` is used, so an ``angle`` whose sign disagrees with
    the ``com`` (the dynamics see ``w^2`` alone) still finds the right point."""
    dm = built.derived
    c = sp.Matrix(body.com)
    if j is None:
        return _numeric(built, c)
    if body.angle is not None:
        rate2 = sp.diff(body.angle, j) ** 2
    elif body.rotation:
        w = angular_jacobian(body, tuple(dm.q))[:, list(dm.q).index(j)]
        rate2 = (w.T * w)[0]
    else:
        rate2 = sp.Integer(1)
    com, curve, rate = _numeric(built, c), _numeric(built, c.diff(j, 2)), _numeric(built, [rate2])

    def joint(qv: np.ndarray) -> np.ndarray:
        r2 = float(rate(qv)[0])
        return com(qv) + (curve(qv) / r2 if r2 > 1e-18 else 0.0)

    return joint


def parts(built: Built) -> list[Part]:
    """The bodies of ``built`` as :class:`Part` s, parents and children linked, or its declared
    points (:func:`point_parts`) when it has any.

    Raises
    ------
    ModelError
        When the model has neither bodies nor points to draw (:func:`check_drawable`).
    """
    check_drawable(built)
    if built.spec.draw:
        return point_parts(built)
    dm = built.derived
    q = list(dm.q)
    bodies = built.spec.mechanics.bodies
    coords = [body_coordinates(b, q) for b in bodies]
    q_ref = _reference(built)
    angles = periodic_coordinates(dm)
    out: list[Part] = []
    for k, b in enumerate(bodies):
        com = _numeric(built, sp.Matrix(b.com))
        j = own_coordinate(bodies, k, q)
        turns = (b.angle is not None or bool(b.rotation)) and j is not None
        swings = not turns and j in angles  # a point mass on a massless rod
        joint = _joint(built, b, j) if turns or swings else com
        kind = "link" if turns or swings else ("box" if coords[k] else "point")
        if turns and np.linalg.norm(joint(q_ref) - com(q_ref)) < 1e-9:
            kind = "wheel"
        rest = coords[k] - ({j} if j is not None else set())
        carriers = [i for i in range(len(bodies)) if i != k and coords[i] and coords[i] <= rest]
        parent = max(carriers, key=lambda i: len(coords[i])) if carriers else None
        out.append(Part(b.name, kind, com, joint, parent))
        if kind == "wheel":
            out[-1].spoke = _spoke(built, b)
            out[-1].radius = _wheel_radius(built, b)
    for k, p in enumerate(out):
        if p.parent is not None:
            out[p.parent].children.append(k)
    return out


def _spoke(built: Built, body: Body) -> Callable[[np.ndarray], np.ndarray]:
    """A unit vector fixed in a wheel (its first body axis), as a function of q."""
    if body.angle is not None:
        a = _numeric(built, sp.Matrix([sp.cos(body.angle), sp.sin(body.angle)]))
        return a
    return _numeric(built, body_rotation(body)[:, 0])


def _wheel_radius(built: Built, body: Body) -> float:
    """The radius of a disc of the wheel's mass and inertia (``I = m r^2 / 2``), 0 if unknown."""
    dm = built.derived
    try:
        m = float(dm.numeric(sp.sympify(body.mass)))
        inertia = body.inertia
        i = float(dm.numeric(inertia if not isinstance(inertia, sp.MatrixBase) else max(inertia)))
    except (TypeError, ValueError):
        return 0.0
    return math.sqrt(2 * i / m) if m > 0 and i > 0 else 0.0


def _reference(built: Built) -> np.ndarray:
    """A generic configuration (no coordinate at a special value) to classify the bodies at."""
    return np.linspace(0.37, 0.91, built.derived.nq)


def coordinates(built: Built, x: np.ndarray) -> np.ndarray:
    """The coordinates of each row of states ``x``."""
    dm = built.derived
    return np.asarray(x, dtype=float)[:, [dm.state_index(s) for s in dm.q]]


@dataclass(frozen=True)
class Projection:
    """World points to the drawing's plane: ``right`` and ``up`` unit vectors."""

    right: np.ndarray
    up: np.ndarray

    def __call__(self, p: np.ndarray) -> np.ndarray:
        return np.array([np.dot(p, self.right), np.dot(p, self.up)])


def projection(built: Built, view: tuple[float, float] = VIEW) -> Projection:
    """Gravity pointing down; a spatial model seen from ``view`` (azimuth, elevation in degrees
    about the gravity axis, azimuth 0 looking along the first horizontal world axis)."""
    dm = built.derived
    g = np.array([float(dm.numeric(sp.sympify(e))) for e in built.spec.gravity], dtype=float)
    dim = len(next(iter(built.spec.draw.values()))) if built.spec.draw else 2 + built.spec.spatial
    if g.size != dim or not np.any(g):
        g = -np.eye(dim)[1 if dim == 2 else 2]
    up = -g / np.linalg.norm(g)
    if dim == 2:
        return Projection(np.array([up[1], -up[0]]), up)
    axis = np.eye(3)[int(np.argmin(np.abs(up)))]
    h1 = axis - np.dot(axis, up) * up
    h1 /= np.linalg.norm(h1)
    h2 = np.cross(up, h1)
    az, el = np.radians(view[0]), np.radians(view[1])
    right = -math.sin(az) * h1 + math.cos(az) * h2
    toward = math.cos(el) * (math.cos(az) * h1 + math.sin(az) * h2) + math.sin(el) * up
    return Projection(right, np.cross(toward, right))


@dataclass(frozen=True)
class Pose:
    """One frame's drawing points (projected): per part its joint and centre of mass, and a
    wheel's spoke end."""

    joints: np.ndarray  # (parts, 2)
    coms: np.ndarray  # (parts, 2)
    spokes: np.ndarray  # (parts, 2), a wheel's spoke end (the com for the others)


def pose(ps: Sequence[Part], proj: Projection, qv: np.ndarray) -> Pose:
    """The projected points of the parts at coordinates ``qv``."""
    joints = np.array([proj(p.joint(qv)) for p in ps])
    coms = np.array([proj(p.com(qv)) for p in ps])
    spokes = coms.copy()
    for k, p in enumerate(ps):
        if p.spoke is not None:
            spokes[k] = proj(p.com(qv) + p.radius * p.spoke(qv))
    return Pose(joints, coms, spokes)


def frame_ticks(t: np.ndarray, fps: float = FPS) -> np.ndarray:
    """The ticks drawn: one per ``1/fps`` s of simulated time, the last tick always."""
    if len(t) < 2:
        return np.arange(len(t))
    dt = float(t[1] - t[0])
    step = max(1, int(round(1.0 / (fps * dt))))
    ticks = np.arange(0, len(t), step)
    return ticks if ticks[-1] == len(t) - 1 else np.append(ticks, len(t) - 1)


def _size(ps: Sequence[Part], poses: Sequence[Pose]) -> float:
    """The mechanism's scale: its longest drawn segment at the first frame (m)."""
    first = poses[0]
    lengths = [float(np.linalg.norm(first.coms[k] - first.joints[k])) for k in range(len(ps))]
    lengths += [
        float(np.linalg.norm(first.joints[c] - first.joints[k]))
        for k, p in enumerate(ps)
        for c in p.children
    ]
    lengths += [p.radius for p in ps]
    return max([v for v in lengths if v > 0], default=0.1)


class Drawing:
    """The artists of the mechanism on one axes, moved to each :class:`Pose`."""

    def __init__(self, ax: Axes, ps: Sequence[Part], scale: float) -> None:
        self.ps, self.ax = ps, ax
        colours = [f"C{k % 10}" for k in range(len(ps))]
        self.links = [
            [
                ax.plot([], [], "-", lw=5, color=colours[k], solid_capstyle="round", zorder=2)[0]
                for _ in range(1 + len(p.children))
            ]
            for k, p in enumerate(ps)
        ]
        self.boxes = {
            k: Rectangle(
                (0, 0), 1.2 * scale, 0.6 * scale, fc=colours[k], ec="k", alpha=0.85, zorder=1
            )
            for k, p in enumerate(ps)
            if p.kind == "box"
        }
        self.wheels = {
            k: Circle((0, 0), p.radius or 0.25 * scale, fc="none", ec=colours[k], lw=2.5, zorder=3)
            for k, p in enumerate(ps)
            if p.kind == "wheel"
        }
        for patch in (*self.boxes.values(), *self.wheels.values()):
            ax.add_patch(patch)
        self.spokes = {
            k: ax.plot([], [], "-", lw=2, color=colours[k], zorder=3)[0] for k in self.wheels
        }
        (self.com_dots,) = ax.plot([], [], "o", ms=4, color="k", zorder=4)
        (self.joint_dots,) = ax.plot([], [], "o", ms=5, mfc="w", mec="k", zorder=5)
        self.scale = scale

    def artists(self) -> list:
        """Every moving artist."""
        return [
            *self.boxes.values(),
            *self.wheels.values(),
            *(line for lines in self.links for line in lines),
            *self.spokes.values(),
            self.com_dots,
            self.joint_dots,
        ]

    def update(self, p: Pose) -> None:
        for k, part in enumerate(self.ps):
            ends = [p.coms[k]] + [p.joints[c] for c in part.children]
            for line, end in zip(self.links[k], ends, strict=True):
                line.set_data([p.joints[k][0], end[0]], [p.joints[k][1], end[1]])
            if k in self.boxes:
                w, h = self.boxes[k].get_width(), self.boxes[k].get_height()
                self.boxes[k].set_xy((p.coms[k][0] - w / 2, p.coms[k][1] - h / 2))
            if k in self.wheels:
                self.wheels[k].center = tuple(p.coms[k])
                self.spokes[k].set_data(
                    [p.coms[k][0], p.spokes[k][0]], [p.coms[k][1], p.spokes[k][1]]
                )
        shown = [k for k, part in enumerate(self.ps) if part.kind in ("link", "wheel")]
        self.com_dots.set_data(p.coms[shown, 0], p.coms[shown, 1])
        self.joint_dots.set_data(p.joints[shown, 0], p.joints[shown, 1])


def _limits(poses: Sequence[Pose], scale: float) -> tuple[tuple[float, float], tuple[float, float]]:
    pts = np.concatenate([np.concatenate([p.joints, p.coms, p.spokes]) for p in poses])
    lo, hi = pts.min(axis=0) - 0.9 * scale, pts.max(axis=0) + 0.9 * scale
    return (float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1]))


def _rail(built: Built, k: int) -> list[float]:
    """The declared travel ends of the box ``k``'s coordinate (none if it has no travel)."""
    q = list(built.derived.q)
    own = own_coordinate(built.spec.mechanics.bodies, k, q)
    return list(built.spec.travel.get(str(own), ())) if own is not None else []


def _ground(
    ax: Axes, ps: Sequence[Part], poses: Sequence[Pose], built: Built, scale: float
) -> None:
    """A pivot fixed to the ground as a triangle; a box on the ground on its rail."""
    for k, p in enumerate(ps):
        if p.parent is not None:
            continue
        if p.kind == "box":
            y = poses[0].coms[k][1] - 0.3 * scale
            ax.axhline(y, color="0.3", lw=1.5, zorder=0)
            for v in _rail(built, k):
                ax.plot([v, v], [y, y + 0.15 * scale], color="r", lw=2, zorder=0)
        elif np.ptp(np.array([pz.joints[k] for pz in poses]), axis=0).max() < 1e-9 * scale:
            j = poses[0].joints[k]
            ax.plot([j[0]], [j[1] - 0.08 * scale], "^", ms=12, color="0.4", zorder=0)


def _caption(built: Built, trace: Trace, i: int) -> str:
    names = list(built.spec.inputs)
    units = [input_unit(built, j) for j in range(len(names))]
    mode = "" if trace.mode is None else MODE_NAMES[Mode(int(trace.mode[i]))]
    inputs = ", ".join(
        f"{n} = {trace.u[i, j]:+.3f}{' ' + units[j] if units[j] else ''}"
        for j, n in enumerate(names)
    )
    return f"t = {trace.t[i]:5.2f} s   {mode}\n{inputs}"


def frames(
    built: Built, trace: Trace, title: str, view: tuple[float, float] = VIEW, fps: float = FPS
) -> list[Image.Image]:
    """The frames of the animation of ``trace`` (palette images of one shared palette)."""
    ps = parts(built)
    proj = projection(built, view)
    qs = coordinates(built, trace.x)
    ticks = frame_ticks(trace.t, fps)
    poses = [pose(ps, proj, qs[i]) for i in ticks]
    scale = _size(ps, poses)
    fig = Figure(figsize=FRAME_SIZE, dpi=FRAME_DPI, layout="constrained")
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_aspect("equal")
    xl, yl = _limits(poses, scale)
    rails = [v for k, p in enumerate(ps) if p.kind == "box" for v in _rail(built, k)]
    xl = (
        min([xl[0], *(v - 0.2 * scale for v in rails)]),
        max([xl[1], *(v + 0.2 * scale for v in rails)]),
    )
    ax.set_xlim(*xl)
    ax.set_ylim(*yl)
    ax.set_xlabel("m")
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.25)
    if proj.up.size == 3:
        ax.set_xlabel(f"m (view: azimuth {view[0]:g} deg, elevation {view[1]:g} deg)")
    ax.set_title(title, fontsize=9)
    _ground(ax, ps, poses, built, scale)
    drawing = Drawing(ax, ps, scale)
    text = ax.text(0.02, 0.98, "", transform=ax.transAxes, va="top", fontsize=8, family="monospace")
    moving = [*drawing.artists(), text]
    for a in moving:
        a.set_animated(True)
    canvas.draw()  # the still part once (layout, axes, ground); each frame blits the rest
    fig.set_layout_engine("none")
    background = canvas.copy_from_bbox(fig.bbox)
    images: list[Image.Image] = []
    palette: Image.Image | None = None
    for i, p in zip(ticks, poses, strict=True):
        drawing.update(p)
        text.set_text(_caption(built, trace, int(i)))
        canvas.restore_region(background)
        for a in moving:
            ax.draw_artist(a)
        rgb = Image.frombuffer("RGBA", canvas.get_width_height(), canvas.buffer_rgba()).convert(
            "RGB"
        )
        palette = palette or rgb.quantize(COLOURS)
        images.append(rgb.quantize(palette=palette, dither=Image.Dither.NONE))
    return images


def save_gif(images: Sequence[Image.Image], path: Path | str, fps: float = FPS) -> Path:
    """Write ``images`` to ``path`` as a looping GIF playing at ``fps``."""
    buffer = io.BytesIO()
    images[0].save(
        buffer,
        format="GIF",
        save_all=True,
        append_images=list(images[1:]),
        duration=int(round(1000 / fps)),
        loop=0,
    )
    return write_file(path, buffer.getvalue())


def player_html(images: Sequence[Image.Image], title: str, fps: float = FPS) -> str:
    """A self-contained HTML page playing ``images`` (embedded PNGs, inline script)."""
    data = []
    for im in images:
        buf = io.BytesIO()
        im.save(buf, format="PNG", optimize=True)
        data.append("data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii"))
    frames_js = ",\n".join(f'"{d}"' for d in data)
    return PLAYER.format(
        title=escape(title), frames=frames_js, last=len(data) - 1, ms=int(1000 / fps)
    )


def save_html(text: str, path: Path | str) -> Path:
    """Write the player page ``text`` to ``path``."""
    return write_file(path, text)


def animate(
    built: Built,
    trace: Trace,
    title: str,
    gif: Path | str,
    html: Path | str,
    view: tuple[float, float] = VIEW,
) -> tuple[Path, Path]:
    """Write the GIF and the HTML player of ``trace``; their paths."""
    images = frames(built, trace, title, view)
    return save_gif(images, gif), save_html(player_html(images, title), html)


PLAYER = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>body {{ font-family: sans-serif; margin: 1em; }} #bar {{ width: 28em; }}</style>
</head><body>
<h3>{title}</h3>
<img id="frame" alt="animation frame"><br>
<button id="play">pause</button>
<input id="bar" type="range" min="0" max="{last}" value="0">
<span id="count"></span>
<script>
const frames = [
{frames}
];
const img = document.getElementById("frame"), bar = document.getElementById("bar");
const button = document.getElementById("play"), count = document.getElementById("count");
let i = 0, timer = null;
function show(k) {{
  i = k; img.src = frames[i]; bar.value = i;
  count.textContent = (i + 1) + " / " + frames.length;
}}
function play() {{
  timer = setInterval(() => show((i + 1) % frames.length), {ms});
  button.textContent = "pause";
}}
function pause() {{ clearInterval(timer); timer = null; button.textContent = "play"; }}
button.onclick = () => (timer === null ? play() : pause());
bar.oninput = () => {{ pause(); show(parseInt(bar.value, 10)); }};
show(0); play();
</script>
</body></html>
"""
