"""The live 3-D scene (viser): the arm, the desired path, the tip trail and live gains.

viser runs in this process on a free loopback port (its own asyncio loop on a daemon
thread); the FastAPI app serves its page and relays its WebSocket under /viser/
(``viser_proxy``). Every scene node is created once in ``ArmScene.__init__``; a
render thread updates them at ``fps`` inside one ``atomic()`` per frame, from the
latest sample the control loop handed over. So the per-frame cost is bounded, no node
is created per frame, and memory stays flat however long the server runs.

With no trial running the scene shows the robot at rest in its current configuration;
a viewer that joins mid-trial gets the whole desired path and the trail so far,
because those are node state on the viser server.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from typing import TypedDict

import numpy as np
import viser

from vgc_core import Geometry, arm_frames, rod_polylines
from vgc_core.backends.base import SampleBlock
from vgc_core.paths import DRAWN_PATH_POINTS, decimate_points
from vgc_core.recording.format import quaternion_xyzw

from .replay import Replay, ReplayFrame

__all__ = ["ArmScene", "PLOT_WINDOW"]

PLOT_WINDOW = 300
"""Points in each rolling plot (10 s at 30 Hz); fixed, because uPlot resends it all."""
TRAIL_POINTS = 4000
"""Tip-trail capacity (at 100 Hz: 40 s of trail; older points are dropped)."""
MAX_TICK_S = 0.25
"""The longest step of the replay clock between two frames, s (see render)."""

_BACKBONE = (225, 225, 235)
_ROD1 = (245, 140, 25)
_ROD2 = (50, 150, 245)
_DESIRED = (70, 210, 100)
_TRAIL = (235, 60, 70)
_GHOST = (150, 110, 220)
_GHOST_TRAIL = (150, 90, 230)


def _disk_mesh(radius: float, height: float, sides: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A closed thin cylinder (vertices, faces) centred on the origin, axis Z."""
    ang = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    ring = np.stack([radius * np.cos(ang), radius * np.sin(ang)], 1)
    bottom = np.column_stack([ring, np.full(sides, -height / 2)])
    top = np.column_stack([ring, np.full(sides, height / 2)])
    verts = np.vstack([bottom, top, [[0, 0, -height / 2], [0, 0, height / 2]]])
    faces = []
    cb, ct = 2 * sides, 2 * sides + 1
    for i in range(sides):
        j = (i + 1) % sides
        faces += [
            [i, j, sides + i],
            [j, sides + j, sides + i],
            [cb, j, i],
            [ct, sides + i, sides + j],
        ]
    return verts.astype(np.float32), np.array(faces, dtype=np.uint32)


class _Latest(TypedDict):
    """The newest live sample the scene shows."""

    t: float
    target: np.ndarray
    lam: float
    kp: float
    kd: float
    S: float
    S_osc: float


def _m2(value: float) -> str:
    return "–" if math.isnan(value) else f"{value:.3g} m²"


def _values_text(latest: _Latest | None) -> str:
    """The live numbers as a small markdown table."""
    head = "| t | \\|Λ\\| | kp (V/m) | kd (V s/m) | S | S_osc |\n|---|---|---|---|---|---|\n"
    if latest is None:
        return head + "| – | – | – | – | – | – |"
    return head + (
        f"| {latest['t']:.2f} s | {latest['lam']:.3f} | {latest['kp']:.1f} | {latest['kd']:.4f} "
        f"| {_m2(latest['S'])} | {_m2(latest['S_osc'])} |"
    )


def _replay_values_text(replay: Replay, shown: list[ReplayFrame]) -> str:
    """The numbers of each replayed trial at the current time."""
    rows = []
    for track, f in zip(replay.tracks, shown, strict=True):
        s_text = "–" if math.isnan(f.S) else f"{f.S:.3g} m²"
        rows.append(
            f"| {track.controller.upper()} | {f.t:.2f} s | {f.lambda_norm:.3f} | "
            f"{f.kp:.1f} | {f.kd:.4f} | {f.error_m * 1000:.2f} mm | {s_text} |"
        )
    return ("| | t | \\|Λ\\| | kp (V/m) | kd (V s/m) | error | S |\n|---|---|---|---|---|---|---|\n"
            + "\n".join(rows))  # fmt: skip


def _segments(points: np.ndarray) -> np.ndarray:
    """Consecutive points as (N-1, 2, 3) line segments."""
    return np.stack([points[:-1], points[1:]], axis=1)


class ArmScene:
    """Owns the viser server, its scene nodes and the render thread."""

    def __init__(self, geometry: Geometry, fps: float = 30.0) -> None:
        self.geometry = geometry
        self.fps = fps
        self.server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        self.server.gui.configure_theme(show_share_button=False, control_width="small")
        self.frames_rendered = 0
        self._rendered_at = 0.0
        self._lock = threading.Lock()
        self._latest: _Latest | None = None
        self._config = np.zeros(4)
        self._trail: deque[np.ndarray] = deque(maxlen=TRAIL_POINTS)
        self._trail_dirty = True
        self._history: deque[tuple[float, float, float, float]] = deque(maxlen=PLOT_WINDOW)
        self.replay: Replay | None = None
        """The replay on screen instead of the live robot, if any."""
        self._replay_drawn = -1
        self._stop = threading.Event()
        self._build()
        self.render()  # the arm at rest is on screen before the first viewer asks
        self._thread = threading.Thread(target=self._render_loop, name="scene", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        return self.server.get_port()

    # -- nodes, created once ---------------------------------------------------
    def _build(self) -> None:
        s = self.server.scene
        g = self.geometry
        n = 2 * g.platforms_per_module
        s.set_up_direction("+z")
        self.server.initial_camera.position = (0.55, -0.7, 1.15)
        self.server.initial_camera.look_at = (0.0, 0.0, 0.55)
        s.add_grid("/grid", width=1.2, height=1.2, cell_size=0.1, position=(0, 0, 0))
        zeros = np.zeros((n + 1, 2, 3))
        self.backbone = s.add_line_segments("/arm/backbone", zeros, _BACKBONE, thickness=0.008)
        rod_colors = np.zeros((6 * n, 2, 3), dtype=np.uint8)
        rod_colors[: 3 * n] = _ROD1
        rod_colors[3 * n :] = _ROD2
        self.rods = s.add_line_segments("/arm/rods", np.zeros((6 * n, 2, 3)), rod_colors,
                                        thickness=0.003)  # fmt: skip
        verts, faces = _disk_mesh(g.rod_radius_m + 0.005, 0.006)
        self.disks = s.add_batched_meshes_simple(
            "/arm/disks", verts, faces, batched_wxyzs=np.tile([1.0, 0, 0, 0], (n + 1, 1)),
            batched_positions=np.zeros((n + 1, 3)), batched_colors=(150, 156, 170),
        )  # fmt: skip
        self.gripper = s.add_icosphere("/arm/gripper", radius=0.012, color=(200, 40, 60))
        self.target = s.add_icosphere("/target", radius=0.007, color=_DESIRED)
        self.desired = s.add_line_segments("/path/desired", np.zeros((1, 2, 3)), _DESIRED,
                                           thickness=0.003)  # fmt: skip
        self.trail = s.add_line_segments(
            "/path/trail", np.zeros((1, 2, 3)), _TRAIL, thickness=0.003
        )
        # The second trial of a two-trial replay: a translucent ghost arm and its trail.
        self.ghost_backbone = s.add_line_segments("/ghost/backbone", zeros, _GHOST,
                                                  thickness=0.006, visible=False)  # fmt: skip
        self.ghost_rods = s.add_line_segments("/ghost/rods", np.zeros((6 * n, 2, 3)), _GHOST,
                                              thickness=0.002, visible=False)  # fmt: skip
        self.ghost_disks = s.add_batched_meshes_simple(
            "/ghost/disks", verts, faces, batched_wxyzs=np.tile([1.0, 0, 0, 0], (n + 1, 1)),
            batched_positions=np.zeros((n + 1, 3)), batched_colors=_GHOST, opacity=0.35,
            visible=False,
        )  # fmt: skip
        self.ghost_gripper = s.add_icosphere("/ghost/gripper", radius=0.012, color=_GHOST,
                                             opacity=0.5, visible=False)  # fmt: skip
        self.ghost_trail = s.add_line_segments(
            "/path/ghost_trail", np.zeros((1, 2, 3)), _GHOST_TRAIL, thickness=0.003, visible=False
        )
        gui = self.server.gui
        self.status = gui.add_markdown("**idle** — the robot at rest")
        self.values = gui.add_markdown(_values_text(None))
        empty = np.zeros(2)
        self.plot_lam = gui.add_uplot(
            (empty, empty), ({"label": "t (s)"}, {"label": "|Λ|", "stroke": "#4c9be8"}),
            title="|Λ|", aspect=2.0, scales={"x": {"time": False}},
        )  # fmt: skip
        self.plot_gains = gui.add_uplot(
            (empty, empty, empty),
            ({"label": "t (s)"}, {"label": "kp", "stroke": "#e8964c", "scale": "kp"},
             {"label": "kd", "stroke": "#5cc46a", "scale": "kd"}),
            title="kp, kd", aspect=2.0,
            scales={"x": {"time": False}, "kp": {"auto": True}, "kd": {"auto": True}},
            axes=({}, {"scale": "kp"}, {"scale": "kd", "side": 1}),
        )  # fmt: skip
        self.show_config(np.zeros(4))

    # -- inputs (any thread) ---------------------------------------------------
    def show_config(self, config: np.ndarray) -> None:
        """Show the arm at ``config`` (rad) on the next frame (the robot at rest)."""
        with self._lock:
            self._config = np.asarray(config, dtype=float).copy()
            self._latest = None

    def start_trial(self, desired_path: np.ndarray, label: str) -> None:
        """A trial begins: draw its whole desired path and clear the trail and plots.
        A replay on screen ends: the live robot always wins the scene."""
        self.stop_replay(redraw=False)
        pts = decimate_points(desired_path, DRAWN_PATH_POINTS)
        with self._lock:
            self._trail.clear()
            self._history.clear()
            self._trail_dirty = True
        with self.server.atomic():
            self.desired.points = _segments(pts)
            self.status.content = f"**running** — {label}"

    def end_trial(self, status: str, reason: str) -> None:
        self.status.content = f"**{status}** — {reason}"

    def start_replay(self, replay: Replay) -> None:
        """Show ``replay`` instead of the robot (the caller refuses this during a trial)."""
        with self._lock:
            old, self.replay = self.replay, replay
            self._replay_drawn = -1
        if old is not None:
            old.close()
        first = replay.tracks[0].signals["x_desired"]
        with self.server.atomic():
            self.desired.points = _segments(decimate_points(first, DRAWN_PATH_POINTS))
            ghost = len(replay.tracks) > 1
            for node in self._ghost_nodes():
                node.visible = ghost

    def stop_replay(self, redraw: bool = True) -> None:
        """Back to the live robot (at rest unless a trial starts)."""
        with self._lock:
            old, self.replay = self.replay, None
            if old is None:
                return
            self._trail.clear()
            self._history.clear()
            self._trail_dirty = True
            self._latest = None
        old.close()
        with self.server.atomic():
            for node in self._ghost_nodes():
                node.visible = False
            if redraw:
                self.desired.points = np.zeros((1, 2, 3), dtype=np.float32)
                self.trail.points = np.zeros((1, 2, 3), dtype=np.float32)
                self.status.content = "**idle** — the robot at rest"
                self.values.content = _values_text(None)

    def _ghost_nodes(self) -> tuple:
        return (self.ghost_backbone, self.ghost_rods, self.ghost_disks, self.ghost_gripper,
                self.ghost_trail)  # fmt: skip

    def __call__(self, block: SampleBlock) -> None:
        """Control-loop subscriber: keep the newest sample and extend the trail."""
        if len(block) == 0:
            return
        i = len(block) - 1
        tips = block.x_actual[:: max(1, len(block) // 10)]
        s = float(block.S[i])
        with self._lock:
            self._config = block.config[i].copy()
            self._latest = {
                "t": float(block.t[i]), "target": block.x_desired[i].copy(),
                "lam": float(block.lambda_norm[i]), "kp": float(block.kp[i]),
                "kd": float(block.kd[i]), "S": s, "S_osc": float(block.S_osc[i]),
            }  # fmt: skip
            self._trail.extend(tips)
            self._trail_dirty = True

    # -- render thread ---------------------------------------------------------
    def _render_loop(self) -> None:
        period = 1.0 / self.fps
        next_t = time.perf_counter()
        while not self._stop.is_set():
            self.render()
            next_t += period
            delay = next_t - time.perf_counter()
            if delay > 0:
                self._stop.wait(delay)
            else:
                next_t = time.perf_counter()

    def render(self) -> None:
        """Draw one frame (one atomic batch of updates): the replay if one is on
        screen, else the newest state of the live robot."""
        now = time.perf_counter()
        # The replay's clock follows the wall, not the frame count: a busy machine that
        # renders fewer frames still plays at the speed asked (one long stall excepted:
        # it advances at most MAX_TICK_S, so the replay never jumps past what was seen).
        elapsed = min(now - self._rendered_at, MAX_TICK_S) if self._rendered_at else 0.0
        self._rendered_at = now
        replay = self.replay
        if replay is not None:
            replay.tick(elapsed)
            if replay.version != self._replay_drawn:
                self._replay_drawn = replay.version
                self._render_replay(replay)
            self.frames_rendered += 1
            return
        with self._lock:
            config = self._config.copy()
            latest = self._latest
            trail = np.array(self._trail) if self._trail_dirty and len(self._trail) > 1 else None
            self._trail_dirty = False
            if latest is not None:
                self._history.append((latest["t"], latest["lam"], latest["kp"], latest["kd"]))
            history = np.array(self._history) if latest is not None else None
        with self.server.atomic():
            self._draw_arm(config, self.backbone, self.rods, self.disks, self.gripper)
            if trail is not None:
                self.trail.points = _segments(trail)
            if latest is not None:
                self.target.position = latest["target"]
                self.values.content = _values_text(latest)
                if history is not None and len(history) >= 2:
                    t = history[:, 0]
                    self.plot_lam.data = (t, history[:, 1])
                    self.plot_gains.data = (t, history[:, 2], history[:, 3])
        self.frames_rendered += 1

    def _draw_arm(self, config: np.ndarray, backbone, rods, disks, gripper) -> None:
        frames = arm_frames(self.geometry, config)
        backbone.points = _segments(np.vstack([frames.positions, frames.tip]))
        rods.points = np.concatenate([_segments(r) for r in rod_polylines(self.geometry, config)])
        disks.batched_positions = frames.positions
        disks.batched_wxyzs = np.array(
            [(w, x, y, z) for x, y, z, w in map(quaternion_xyzw, frames.rotations)]
        )
        gripper.position = frames.tip

    def _render_replay(self, replay: Replay) -> None:
        t = replay.t
        shown = [track.frame(t, TRAIL_POINTS) for track in replay.tracks]
        a = shown[0]
        history = replay.tracks[0].history(t, PLOT_WINDOW / self.fps, PLOT_WINDOW)
        names = " vs ".join(f"{tr.controller.upper()} {tr.name}" for tr in replay.tracks)
        mode = "playing" if replay.playing else "paused"
        with self.server.atomic():
            self._draw_arm(a.config, self.backbone, self.rods, self.disks, self.gripper)
            self.trail.points = (
                _segments(a.trail) if len(a.trail) > 1 else np.zeros((1, 2, 3), dtype=np.float32)
            )
            self.target.position = a.target
            if len(shown) > 1:
                b = shown[1]
                self._draw_arm(b.config, self.ghost_backbone, self.ghost_rods, self.ghost_disks,
                               self.ghost_gripper)  # fmt: skip
                self.ghost_trail.points = (
                    _segments(b.trail)
                    if len(b.trail) > 1
                    else np.zeros((1, 2, 3), dtype=np.float32)
                )
            self.status.content = (
                f"**replay** ({mode}, {replay.speed:g}×) — {names}: "
                f"t = {t:.2f} / {replay.duration_s:.2f} s"
                + (" — ghost: the second trial" if len(shown) > 1 else "")
            )
            self.values.content = _replay_values_text(replay, shown)
            if len(history) >= 2:
                self.plot_lam.data = (history[:, 0], history[:, 1])
                self.plot_gains.data = (history[:, 0], history[:, 2], history[:, 3])

    def describe(self) -> dict[str, object]:
        """What the scene holds now (for GET /api/scene and the tests)."""
        return {
            "frames_rendered": self.frames_rendered,
            "fps": self.fps,
            "clients": len(self.server.get_clients()),
            "nodes": {
                "backbone_segments": int(len(self.backbone.points)),
                "rod_segments": int(len(self.rods.points)),
                "disks": int(len(self.disks.batched_positions)),
                "desired_path_segments": int(len(self.desired.points)),
                "trail_segments": int(len(self.trail.points)),
            },
            "tip": [float(v) for v in self.gripper.position],
            "ghost": {
                "visible": bool(self.ghost_backbone.visible),
                "tip": [float(v) for v in self.ghost_gripper.position],
                "trail_segments": int(len(self.ghost_trail.points)),
            },  # fmt: skip
            "status": self.status.content,
            "replay": None if self.replay is None else self.replay.state(),
        }

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        if self.replay is not None:
            self.replay.close()
        self.server.stop()
