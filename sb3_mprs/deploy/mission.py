"""``SearchMission``: the bridge between a real search flight and the grid world a policy was trained in.

A ground station (or the UAV's companion computer) holds one :class:`SearchMission`.  It owns
what the env owned in training: the Bayesian belief filter (one map per target), the UAVs' grid
poses and the step counter.  The filter is a :class:`~sb3_mprs.envs.tracker.BeliefTracker` of one
world, the object :class:`~sb3_mprs.envs.engine.SearchEngine` (and so
:class:`~sb3_mprs.envs.UAVSearchEnv`) holds: the same initial belief, kernel, prediction, exact
Bayes update and ``eta_exist`` test, not a copy of them; the moves go through
:func:`sb3_mprs.envs.kinematics.step_uavs`.  One decision cycle::

    mission = SearchMission("field", origin_m=(x0, y0), target_starts_m=[(xc, yc)], uav_starts_m=[(xu, yu)])
    while not mission.done:
        wp = mission.step(policy)[0]        # next waypoint (m) and heading (deg); belief predicted dt ahead
        fly_to(wp.x_m, wp.y_m, wp.bearing_deg)
        found = mission.report_detection(uav_xy_m, [detector_fired])   # exact Bayes update, confirmation

**Frames.**  The search area is a square of ``G x G`` cells of ``cell_size_m`` metres, axis-aligned
with the local metric frame (e.g. ENU east/north) whose coordinates the caller uses;
``origin_m`` is the area's corner of lowest ``x`` and ``y`` (the outer corner of cell ``(0, 0)``).
Cell ``(cx, cy)`` covers ``x0 + cx s <= x < x0 + (cx + 1) s`` (and the same in ``y``), so a
point on an edge between two cells belongs to the cell of larger index; the area's far edges
``x = x0 + G s`` and ``y = y0 + G s`` belong to the last cells (the area is closed).  Points
farther than ``tolerance_m`` outside raise ``ValueError``; points within it snap to the edge cell.
Headings follow :mod:`sb3_mprs.envs.kinematics`: degrees counter-clockwise from the grid's
``+x`` axis, multiples of 45; :attr:`Waypoint.bearing_deg` gives the compass-style bearing
(clockwise from ``+y``, i.e. from north when ``+y`` is north).

**Timing.**  As in the env, one step is ``dt = cell_size_m / uav_speed`` seconds: :meth:`step`
builds the local observations of the current state, asks the policy, moves each UAV's pose to the
commanded cell (the kinematics' boundary rule applied) and predicts every belief one step
ahead; the detector's reading at the new cell then enters with :meth:`report_detection`.
Stepping, then reporting every UAV's reading in one :meth:`report_detections` call, reproduces
the env's beliefs exactly (tested).

**Confirmation.**  A report with ``z = 1`` whose posterior at that cell reaches ``eta_exist``
confirms the target found (its map is zeroed and it leaves the search), as in the env.  A real
flight has no ground truth, so a confirmation caused by a false alarm counts as a find too;
the env counts those separately (``false_confirmations``) and keeps searching.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_mprs._arrays import readonly
from sb3_mprs._validation import check_int, check_real
from sb3_mprs.envs import belief
from sb3_mprs.envs.config import SearchConfig, make_config
from sb3_mprs.envs.kinematics import ACTION_NAMES, ACTION_TURNS, N_HEADINGS, step_uavs
from sb3_mprs.envs.state import LocalLayout, StateLayout
from sb3_mprs.envs.tracker import BeliefTracker
from sb3_mprs.rollout import PolicyLike, as_policy, predict_actions

HEADING_STEP_DEG = 360.0 / N_HEADINGS


@dataclass(frozen=True)
class Waypoint:
    """One UAV's command for the next step."""

    uav: int
    """Index of the UAV (``uav_0`` is 0)."""
    x_m: float
    """Centre of the next cell, ``x`` in metres (the caller's frame)."""
    y_m: float
    """Centre of the next cell, ``y`` in metres."""
    heading_deg: float
    """Heading of the move into that cell: degrees counter-clockwise from the grid's ``+x`` (0, 45, ..., 315)."""
    cell: tuple[int, int]
    """The next cell ``(cx, cy)``."""
    action: int
    """The policy's action (0 straight, 1 left 45, 2 left 90, 3 right 45, 4 right 90)."""
    as_requested: bool
    """False when the boundary rule replaced the requested turn (the requested move would leave the area)."""
    step: int
    """Step counter after this command (the env's ``num_steps``)."""

    @property
    def bearing_deg(self) -> float:
        """The heading as a bearing: degrees clockwise from ``+y`` (from north in an ENU frame), in ``[0, 360)``."""
        return (90.0 - self.heading_deg) % 360.0

    @property
    def action_name(self) -> str:
        """``"straight"``, ``"left45"``, ``"left90"``, ``"right45"`` or ``"right90"``."""
        return ACTION_NAMES[self.action]


Report = tuple[Sequence[float] | np.ndarray, Any]
"""``(uav_xy_m, detections)``: one UAV's position when its image was taken and its detector's output."""


class SearchMission:
    """Belief filter, UAV poses and policy observations of a real search, in metres.

    :param config: the scenario the policy was trained on (name or :class:`SearchConfig`;
        default ``"field"``: 10 x 10 cells of 10 m, one UAV, one car)
    :param origin_m: ``(x0, y0)``, the area's corner of lowest coordinates, in metres
    :param target_starts_m: each target's known start position ``(n_targets, 2)`` in metres (a
        single ``(x, y)`` for one target)
    :param uav_starts_m: each UAV's start position ``(n_uavs, 2)`` in metres (a single ``(x, y)``
        for one UAV)
    :param uav_headings_deg: each UAV's start heading, degrees counter-clockwise from ``+x``,
        rounded to the nearest multiple of 45 (a scalar applies to every UAV)
    :param tolerance_m: how far outside the area a position may be and still snap to the edge cell
    """

    def __init__(
        self,
        config: SearchConfig | str = "field",
        *,
        origin_m: Sequence[float] = (0.0, 0.0),
        target_starts_m: Sequence[float] | Sequence[Sequence[float]] | np.ndarray,
        uav_starts_m: Sequence[float] | Sequence[Sequence[float]] | np.ndarray,
        uav_headings_deg: float | Sequence[float] | np.ndarray = 0.0,
        tolerance_m: float = 0.0,
    ) -> None:
        self.config = make_config(config)
        cfg = self.config
        origin = np.asarray(origin_m, dtype=np.float64)
        if origin.shape != (2,) or not np.isfinite(origin).all():
            raise ValueError(f"origin_m must be two finite numbers (x0, y0) in metres, got {origin_m!r}")
        self.origin_m = (float(origin[0]), float(origin[1]))
        check_real("tolerance_m", tolerance_m, 0.0)
        self.tolerance_m = float(tolerance_m)
        self.layout = LocalLayout.from_config(cfg)
        self.state_layout = StateLayout.from_config(cfg)
        self._footprint, self._footprint_pd = belief.sensor_footprint(cfg.sensor_lambda, cfg.p_max, cfg.p_min)
        self._target_start = self._cells_of(target_starts_m, cfg.n_targets, "target_starts_m")
        self._uav_pos = self._cells_of(uav_starts_m, cfg.n_uavs, "uav_starts_m")
        self._uav_heading = _heading_indices(uav_headings_deg, cfg.n_uavs, "uav_headings_deg")
        self._tracker = BeliefTracker(cfg, n_copies=1)
        self._tracker.reset(self._target_start[None])
        self._first_detection = np.full(cfg.n_targets, -1, dtype=np.int64)
        self._t = 0

    # ----------------------------------------------------------------- coordinates
    def metres_to_cell(self, x: float, y: float) -> tuple[int, int]:
        """The cell ``(cx, cy)`` containing the point ``(x, y)`` (metres); see the module docstring for edges.

        :raises ValueError: the point is farther than ``tolerance_m`` outside the area
        """
        return (self._axis_to_cell(x, 0, "x"), self._axis_to_cell(y, 1, "y"))

    def cell_to_metres(self, cx: int, cy: int) -> tuple[float, float]:
        """Centre of cell ``(cx, cy)`` in metres.

        :raises TypeError: a non-integer index
        :raises ValueError: an index outside ``[0, grid_size - 1]``
        """
        g, s = self.config.grid_size, self.config.cell_size_m
        out: list[float] = []
        for name, value, origin in (("cx", cx, self.origin_m[0]), ("cy", cy, self.origin_m[1])):
            check_int(f"{name} (a cell index of the {g}x{g} area)", value, 0, g - 1)
            out.append(origin + (int(value) + 0.5) * s)
        return (out[0], out[1])

    def footprint_cells(self, uav_xy_m: Sequence[float] | np.ndarray) -> np.ndarray:
        """Cells a UAV at ``uav_xy_m`` observes, inside the area, own cell first: int ``(k, 2)``.

        Its detections (:meth:`report_detection`) are given in this order.
        """
        cell = np.array(self._point_to_cell(uav_xy_m, "uav_xy_m"))
        cells = cell[None] + self._footprint
        g = self.config.grid_size
        return cells[((cells >= 0) & (cells < g)).all(axis=1)]

    # ------------------------------------------------------------------- state
    @property
    def num_steps(self) -> int:
        """Steps commanded so far (the env's ``num_steps``)."""
        return self._t

    @property
    def beliefs(self) -> np.ndarray:
        """Posterior ``(n_targets, G, G)`` over each target's cell, indexed ``[j, cx, cy]`` (a read-only view of
        the current maps; :meth:`step` and the reports replace them, so read the property again after either)."""
        return readonly(self._beliefs)

    @property
    def coverage(self) -> np.ndarray:
        """Coverage map ``C(g) = sum_j b_j(g)`` over unfound targets, ``(G, G)``."""
        return self._tracker.coverage[0]

    @property
    def p_remain(self) -> np.ndarray:
        """Per target, the probability that it is still in the area (found targets: 0), ``(n_targets,)``."""
        return self._beliefs.reshape(self.config.n_targets, -1).sum(axis=1)

    @property
    def found(self) -> np.ndarray:
        """``(n_targets,)`` bool: confirmed found."""
        return readonly(self._found)

    @property
    def first_detection_steps(self) -> np.ndarray:
        """Step of each target's confirmation, -1 if not found."""
        return readonly(self._first_detection)

    @property
    def uav_cells(self) -> np.ndarray:
        """Each UAV's current (commanded) cell, ``(n_uavs, 2)``."""
        return readonly(self._uav_pos)

    @property
    def uav_headings_deg(self) -> np.ndarray:
        """Each UAV's heading, degrees counter-clockwise from ``+x``, ``(n_uavs,)``."""
        return self._uav_heading * HEADING_STEP_DEG

    @property
    def done(self) -> bool:
        """Every target found, or ``max_steps`` reached (past it the policy's time input leaves its range)."""
        return bool(self._found.all()) or self._t >= self.config.max_steps

    def set_pose(self, uav: int, xy_m: Sequence[float] | np.ndarray, heading_deg: float) -> None:
        """Re-synchronise one UAV's pose with telemetry (e.g. after it deviated from the commanded cell).

        :param uav: UAV index in ``[0, n_uavs - 1]``
        :param xy_m: its position in metres
        :param heading_deg: its heading, degrees counter-clockwise from ``+x`` (rounded to 45)
        """
        check_int("uav", uav, 0, self.config.n_uavs - 1)
        self._uav_pos[uav] = self._point_to_cell(xy_m, "xy_m")
        self._uav_heading[uav] = _heading_indices(heading_deg, 1, "heading_deg")[0]

    # ------------------------------------------------------------- observations
    def local_observations(self) -> np.ndarray:
        """Every UAV's local observation, ``(n_uavs, L)`` float32, exactly as the env builds ``obs[agent]["local"]``."""
        cfg = self.config
        remaining = 1.0 - self._found.sum() / cfg.n_targets
        return self.layout.encode(self._uav_pos, self._uav_heading, self._t / cfg.max_steps, remaining, self._beliefs)

    def observation(self) -> dict[str, np.ndarray]:
        """Every UAV's full observation, true global state included: ``{"local": (n_uavs, L), "state": (n_uavs, S)}``.

        What the env's ``obs[agent]`` holds, for checks and logging; :meth:`step` gives the policy the
        ``"local"`` entry with the state zeroed (:func:`sb3_mprs.rollout.policy_observation`), as in evaluation.
        """
        state = self.state_layout.encode(
            self._uav_pos, self._uav_heading, self._t / self.config.max_steps, self._found, self._beliefs
        )
        local = self.local_observations()
        return {"local": local, "state": self.state_layout.critic_states(state[None], local[None])[0]}

    # --------------------------------------------------------------------- step
    def step(self, policy: PolicyLike) -> list[Waypoint]:
        """Ask ``policy`` for every UAV's action, command the moves and predict the beliefs one step ahead.

        :param policy: a :class:`~sb3_mprs.rollout.Policy` (an :class:`~sb3_mprs.MPRSPPO` model, an
            :class:`~sb3_mprs.deploy.ExportedActor`, a heuristic from :mod:`sb3_mprs.baselines`),
            called through :func:`sb3_mprs.rollout.predict_actions` on :meth:`local_observations`
            with the state zeroed and ``deterministic=True``; or a callable
            ``local (n_uavs, L) -> actions (n_uavs,)``
        :return: one :class:`Waypoint` per UAV, in index order
        :raises RuntimeError: the mission is :attr:`done`
        :raises TypeError: the policy is neither, or returned non-integer actions
        :raises ValueError: the policy reads another observation size, or returned actions of the
            wrong shape or outside ``[0, 4]``
        """
        if self.done:
            raise RuntimeError(
                f"the mission is done (found: {self._found.tolist()}, step {self._t} of max_steps "
                f"{self.config.max_steps}); build a new SearchMission to search again"
            )
        actions = self._ask(policy)
        requested = (self._uav_heading + ACTION_TURNS[actions]) % N_HEADINGS
        self._uav_pos, self._uav_heading = step_uavs(self._uav_pos, self._uav_heading, actions, self.config.grid_size)
        self._tracker.predict()
        self._t += 1
        out = []
        for i in range(self.config.n_uavs):
            cx, cy = int(self._uav_pos[i, 0]), int(self._uav_pos[i, 1])
            x, y = self.cell_to_metres(cx, cy)
            out.append(
                Waypoint(
                    uav=i,
                    x_m=x,
                    y_m=y,
                    heading_deg=float(self._uav_heading[i] * HEADING_STEP_DEG),
                    cell=(cx, cy),
                    action=int(actions[i]),
                    as_requested=bool(requested[i] == self._uav_heading[i]),
                    step=self._t,
                )
            )
        return out

    # ------------------------------------------------------------------ sensing
    def report_detection(self, uav_xy_m: Sequence[float] | np.ndarray, detections: Any) -> np.ndarray:
        """One UAV's detector output at ``uav_xy_m``: the exact Bayes update and confirmation by ``eta_exist``.

        :param uav_xy_m: where the UAV was when the image was taken (metres); its footprint is
            :meth:`footprint_cells` of that point
        :param detections: per target, whether the onboard detector fired for it: bool
            ``(n_targets,)`` for a one-cell footprint (the default), else ``(n_targets, k)`` with
            one reading per footprint cell in :meth:`footprint_cells` order
        :return: indices of the targets this report confirmed found (int, possibly empty)
        """
        return self.report_detections([(uav_xy_m, detections)])

    def report_detections(self, reports: Sequence[Report]) -> np.ndarray:
        """Several UAVs' simultaneous reports in one Bayes update (what the env does within a step).

        Readings of one cell by several UAVs are independent: their likelihood ratios multiply.

        :param reports: ``(uav_xy_m, detections)`` pairs as in :meth:`report_detection`
        :return: indices of the targets confirmed found (int, possibly empty)
        """
        cfg = self.config
        n_t, g = cfg.n_targets, cfg.grid_size
        if isinstance(reports, (str, bytes)) or not isinstance(reports, Sequence) or len(reports) == 0:
            raise ValueError(f"reports must be a non-empty sequence of (uav_xy_m, detections) pairs, got {reports!r}")
        cells_l, pd_l, z_l = [], [], []
        for r, report in enumerate(reports):
            if not isinstance(report, (tuple, list)) or len(report) != 2:
                raise ValueError(f"reports[{r}] must be a (uav_xy_m, detections) pair, got {report!r}")
            xy, det = report
            cell = np.array(self._point_to_cell(xy, f"reports[{r}] uav_xy_m"))
            cells = cell[None] + self._footprint
            inside = ((cells >= 0) & (cells < g)).all(axis=1)
            z = _detections(det, n_t, int(inside.sum()), f"reports[{r}] detections")
            cells_l.append(cells[inside])
            pd_l.append(self._footprint_pd[inside])
            z_l.append(z)
        tracker = self._tracker
        lin = tracker.cell_index(np.concatenate(cells_l))[None]  # (1, R): the one world's readings
        z = np.concatenate(z_l, axis=1)[None]  # (1, n_targets, R)
        post_at = tracker.observe(lin, np.ones(lin.shape, dtype=bool), z, np.concatenate(pd_l))
        # no ground truth in flight: every confirmable reading is a find (the engine keeps the true ones)
        newly = np.flatnonzero(tracker.confirmable(z, post_at)[0].any(axis=1))
        if newly.size:
            tracker.mark_found(np.zeros_like(newly), newly)
            self._first_detection[newly] = self._t
        return newly

    # ----------------------------------------------------------------- private
    @property
    def _beliefs(self) -> np.ndarray:
        """The tracker's ``(n_targets, G, G)`` maps (a writable view; the tracker replaces its maps each update)."""
        return self._tracker.beliefs[0]

    @property
    def _found(self) -> np.ndarray:
        """The tracker's ``(n_targets,)`` finds (a writable view)."""
        return self._tracker.found[0]

    def _ask(self, policy: PolicyLike) -> np.ndarray:
        obs_size = getattr(policy, "obs_size", None)
        if isinstance(obs_size, int) and obs_size != self.layout.size:
            raise ValueError(
                f"the policy reads local observations of size {obs_size}, but this mission's scenario "
                f"({self.config.n_uavs} UAVs, {self.config.grid_size}x{self.config.grid_size} cells) has size "
                f"{self.layout.size}"
            )
        return predict_actions(as_policy(policy), self.local_observations(), self.state_layout.critic_size)

    def _axis_to_cell(self, value: float, axis: int, name: str) -> int:
        check_real(f"{name} (metres)", value)
        g, s = self.config.grid_size, self.config.cell_size_m
        lo = self.origin_m[axis]
        hi = lo + g * s
        if not (lo - self.tolerance_m <= value <= hi + self.tolerance_m):
            raise ValueError(
                f"{name}={float(value)!r} m is outside the search area: {name} must be in [{lo}, {hi}] m "
                f"(origin {lo} m + {g} cells of {s} m, tolerance {self.tolerance_m} m)"
            )
        # 1e-9 cell of slack so that a point on an edge, up to rounding, goes to the higher cell
        return int(min(max(math.floor((value - lo) / s + 1e-9), 0), g - 1))

    def _point_to_cell(self, xy: Any, name: str) -> tuple[int, int]:
        point = np.asarray(xy, dtype=np.float64) if not isinstance(xy, np.ndarray) else xy
        if point.shape != (2,):
            raise ValueError(f"{name} must be one (x, y) position in metres, got {xy!r}")
        return self.metres_to_cell(float(point[0]), float(point[1]))

    def _cells_of(self, points: Any, n: int, name: str) -> np.ndarray:
        array = np.asarray(points, dtype=np.float64)
        if array.shape == (2,) and n == 1:
            array = array[None]
        if array.shape != (n, 2):
            raise ValueError(f"{name} must have shape ({n}, 2) (one (x, y) in metres per item), got {array.shape}")
        return np.array([self.metres_to_cell(float(x), float(y)) for x, y in array], dtype=np.int64).reshape(n, 2)

    def __repr__(self) -> str:
        return (
            f"SearchMission({self.config.n_uavs} UAV(s), {self.config.n_targets} target(s), "
            f"{self.config.grid_size}x{self.config.grid_size} cells of {self.config.cell_size_m} m, "
            f"origin {self.origin_m}, step {self._t}/{self.config.max_steps})"
        )


# ------------------------------------------------------------------------- helpers
def _heading_indices(degrees: Any, n: int, name: str) -> np.ndarray:
    array = np.asarray(degrees, dtype=np.float64)
    if array.ndim == 0:
        array = np.full(n, float(array))
    if array.shape != (n,) or not np.isfinite(array).all():
        raise ValueError(f"{name} must be a finite number or {n} finite numbers of degrees, got {degrees!r}")
    # nearest multiple of 45 degrees (halfway rounds counter-clockwise)
    return (np.floor(array / HEADING_STEP_DEG + 0.5).astype(np.int64)) % N_HEADINGS


def _detections(det: Any, n_targets: int, k: int, name: str) -> np.ndarray:
    array = np.asarray(det)
    if array.dtype != bool:
        if not np.issubdtype(array.dtype, np.number) or not np.isin(array, (0, 1)).all():
            raise ValueError(f"{name} must be booleans (or 0/1), got {det!r}")
        array = array.astype(bool)
    if array.shape == (n_targets,) and k == 1:
        array = array[:, None]
    if array.shape != (n_targets, k):
        one = f"({n_targets},) or " if k == 1 else ""
        raise ValueError(
            f"{name} must have shape {one}({n_targets}, {k}): one reading per target and per footprint "
            f"cell inside the area, got shape {array.shape}"
        )
    return array
