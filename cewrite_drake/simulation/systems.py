"""LeafSystems the simulation layer adds for either robot: pushes on the pen and the ink.

* :class:`PerturbationInjector`: ``ExternallyAppliedSpatialForce`` on the pen during windows.
* :class:`InkTrace`: the ink the pen leaves on the paper (and, for a pen with no geometry,
  the pen itself) in Meshcat and in its recording.

Notation: monogram (p_WP: position of the pen tip P in the world W).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Cylinder, Rgba
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem

from ..numerics.frames import WritingPlane


#: The ink's height over the writing plane [m]. The pen tip presses into the paper (0.2-0.3 mm
#: for the KUKA's 2 N on point contact), and the KUKA's sheet is drawn 0.2 mm over its writing
#: surface: ink at the tip, or 0.05 mm over the plane, was hidden under the drawn paper. 0.3 mm
#: is above both papers and far more than the depth buffer resolves at the cameras' distances
#: (~1.5 um at 0.5 m with Meshcat's 0.01 m near plane).
INK_LIFT_M = 3e-4


class PerturbationInjector(LeafSystem):
    """Pushes on the pen: an ``ExternallyAppliedSpatialForce`` list during time windows.

    Each push acts on ``[t0, t1)`` along ``normal`` / ``tangent`` (the reference's local frame
    at its first sample at or after the current time) or a ``fixed`` world vector, with its magnitude
    [N]; a ``gaussian`` push multiplies the magnitude by its own input ``noise_<i>`` (a unit
    Gaussian from Drake's ``RandomSource``, sample-and-hold, seeded per Context through
    ``SetRandomContext``). The force is split equally among the application points (the pen
    body, or the fingertips that hold a virtual pen).

    Args:
        pushes: the scenario's :class:`~cewrite_drake.simulation.scenario.Push` list.
        t: (T,) times [s] of the reference samples; tangent, normal: (T, 3) their local frame in W.
        points: [(body index, p_BQ (3,) [m])] where the force is applied.

    Input ports: ``noise_<i>`` (1) for each gaussian push i.
    Output ports: ``spatial_forces`` (list of ExternallyAppliedSpatialForce), ``force`` (3) the
    total push on the pen in the world [N].
    """

    def __init__(self, pushes, *, t, tangent, normal, points):
        super().__init__()
        self._t = np.asarray(t, dtype=float)
        self._tangent = np.asarray(tangent, dtype=float)
        self._normal = np.asarray(normal, dtype=float)
        self._points = [(body, np.asarray(p_BQ, dtype=float)) for body, p_BQ in points]
        windows = []
        for i, p in enumerate(pushes):
            vector = np.asarray(p.vector, dtype=float)
            vector = vector / np.linalg.norm(vector) if np.linalg.norm(vector) > 0 else vector
            noise = self.DeclareVectorInputPort(f"noise_{i}", 1) if p.profile == "gaussian" else None
            windows.append((float(p.window[0]), float(p.window[1]), p.direction, vector, float(p.magnitude_N), noise))
        self._windows = tuple(windows)
        self._forces_port = self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]), self.CalcSpatialForces
        )
        self._force_port = self.DeclareVectorOutputPort("force", 3, self.CalcForce)

    def noise_ports(self):
        """The ``noise_<i>`` input ports, in push order (gaussian pushes only)."""
        return [w[5] for w in self._windows if w[5] is not None]

    def force(self, context) -> np.ndarray:
        """The total push (3,) [N] in the world at the context's time."""
        t = context.get_time()
        f = np.zeros(3)
        for t0, t1, mode, vector, magnitude, noise in self._windows:
            if not (t0 <= t < t1):
                continue
            if mode == "fixed":
                d = vector
            else:
                i = int(np.clip(np.searchsorted(self._t, t), 0, len(self._t) - 1))
                d = self._normal[i] if mode == "normal" else self._tangent[i]
            scale = magnitude * (noise.Eval(context)[0] if noise is not None else 1.0)
            f = f + scale * d
        return f

    def CalcForce(self, context, output):
        output.SetFromVector(self.force(context))

    def CalcSpatialForces(self, context, output):
        t = context.get_time()
        if not any(w[0] <= t < w[1] for w in self._windows):
            output.set_value([])  # no push now: nothing to build
            return
        share = self.force(context) / len(self._points)
        forces = []
        for body, p_BQ in self._points:
            force = ExternallyAppliedSpatialForce()
            force.body_index = body
            force.p_BoBq_B = p_BQ
            force.F_Bq_W = SpatialForce(np.zeros(3), share)
            forces.append(force)
        output.set_value(forces)


class InkTrace(LeafSystem):
    """Draws the ink in Meshcat as a few flat ribbons on the paper (not an object per dot); with
    ``pen_length`` it also draws the pen (a cylinder from the ``pen_base`` input to the tip), for
    a pen that has no geometry of its own.

    Every ``period`` seconds the tip is sampled (a discrete update; the samples are the system's
    abstract state) while it is within ``tolerance`` of the paper; every ``piece_s`` seconds the
    samples since the last piece become one ribbon (a triangle mesh of ``2 dot_radius`` width
    through the tip's contact points, its projections onto the paper, ``lift`` above it; the
    piece's first point repeating the last one's end so the ink is continuous), hidden until
    that time in a Meshcat recording: the replay draws the ink as the pen goes, one piece at a
    time, with ``end / piece_s`` objects in all (a gap in the ink starts a new strip).

    Args:
        meshcat: the Meshcat instance.
        plane: the paper.
        period: sampling period [s].
        tolerance: largest tip height over the paper that still inks [m].
        dot_radius: half the ink's width [m].
        pen_length: length of the drawn pen [m], or None for no pen (and no ``pen_base`` port).
        prefix: Meshcat path of the ink.
        piece_s: how much time one ribbon covers [s].
        lift: height of the ink over the writing plane [m] (:data:`INK_LIFT_M`: over the
            paper's drawn face; the pressed tip itself is below it).

    Input ports: ``pen_tip`` (3) p_WP [m]; with ``pen_length``: ``pen_base`` (3) [m].
    Abstract state: the samples of the current piece, a list of (p_WP (3,) or None for a gap).
    """

    def __init__(self, meshcat, *, plane: WritingPlane, period: float, tolerance: float = 0.002,
                 dot_radius: float = 0.0006, pen_length: float | None = None, prefix: str = "ink",
                 piece_s: float = 0.1, lift: float | None = None):
        super().__init__()
        self._meshcat = meshcat
        self._plane = plane
        self._period = float(period)
        self._every = max(1, int(round(float(piece_s) / self._period)))
        self._tolerance = float(tolerance)
        self._prefix = prefix
        self._half_width = float(dot_radius)
        self._lift = INK_LIFT_M if lift is None else float(lift)
        self._ink = Rgba(0.05, 0.1, 0.6, 1.0)
        self.pen_tip_port = self.DeclareVectorInputPort("pen_tip", 3)
        self.pen_base_port = None
        self._samples = self.DeclareAbstractState(AbstractValue.Make([]))
        meshcat.Delete(prefix)
        if pen_length is not None:
            self.pen_base_port = self.DeclareVectorInputPort("pen_base", 3)
            meshcat.SetObject(f"{prefix}/pen", Cylinder(0.004, float(pen_length)), Rgba(0.8, 0.1, 0.1, 1.0))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self.Sample)

    def ribbon(self, points) -> tuple[np.ndarray, np.ndarray]:
        """(vertices (3, 2 m), faces (3, 2 (m - 1))) of a flat strip of the ink's width along
        ``points`` (m, 3) [m] (pen tips) projected onto the paper, ``lift`` above it: each pair
        of vertices is centred on a contact point, across the path."""
        n = self._plane.normal
        p = np.asarray(points, dtype=float)
        p = p - np.outer((p - self._plane.origin) @ n, n)  # the contact points: on the plane
        d = np.gradient(p, axis=0) if len(p) > 1 else np.zeros_like(p)
        side = np.cross(n, d)
        length = np.linalg.norm(side, axis=1, keepdims=True)
        side = np.where(length > 1e-12, side / np.maximum(length, 1e-12), 0.0)
        p = p + self._lift * n
        vertices = np.empty((2 * len(p), 3))
        vertices[0::2], vertices[1::2] = p - self._half_width * side, p + self._half_width * side
        k = np.arange(len(p) - 1)
        faces = np.vstack([np.column_stack([2 * k, 2 * k + 1, 2 * k + 2]), np.column_stack([2 * k + 1, 2 * k + 3, 2 * k + 2])])
        return vertices.T, faces.T

    def Sample(self, context, state):
        t = context.get_time()
        tip = np.array(self.pen_tip_port.Eval(context))
        if self.pen_base_port is not None:
            base = self.pen_base_port.Eval(context)
            axis = tip - base
            length = float(np.linalg.norm(axis))
            if length > 0:
                R = RotationMatrix.MakeFromOneVector(axis / length, 2)
                self._meshcat.SetTransform(f"{self._prefix}/pen", RigidTransform(R, 0.5 * (tip + base)), t)
        samples = list(context.get_abstract_state(self._samples).get_value())
        samples.append(tip if (tip - self._plane.origin) @ self._plane.normal <= self._tolerance else None)
        k = int(round(t / self._period))
        if k % self._every == 0 and len(samples) > 1:
            self._draw(samples, k // self._every, t)
            samples = samples[-1:]  # the next piece starts where this one ends
        state.get_mutable_abstract_state(int(self._samples)).set_value(samples)

    def _draw(self, samples, piece: int, t: float) -> None:
        strips, current = [], []
        for p in samples + [None]:
            if p is None:
                if len(current) > 1:
                    strips.append(current)
                current = []
            else:
                current.append(p)
        for j, strip in enumerate(strips):
            path = f"{self._prefix}/ribbons/{piece:05d}_{j}"
            vertices, faces = self.ribbon(strip)
            self._meshcat.SetTriangleMesh(path, vertices, faces, self._ink)
            self._meshcat.SetProperty(path, "visible", False, 0.0)
            self._meshcat.SetProperty(path, "visible", True, t)
