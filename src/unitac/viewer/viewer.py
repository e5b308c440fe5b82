"""`Viewer`: the robot, its markers, the collection target and the live touch, in a browser.

Producers (a source loop, the collector, the estimator) hand the viewer plain values through
methods that never block: each stores the value in a latest-value slot (or appends to a
bounded deque) and returns. The viewer's own thread wakes at <= 30 Hz, takes what changed and
sends only poses, positions, colours and plot data to the browser; meshes are sent once.

Frames: everything is drawn in the robot base frame (FR3 base link; Spot body frame, x forward,
y left, z up), which is the viewer's world frame; z is up.
"""

from __future__ import annotations

import collections
import contextlib
import io
import queue
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError, DependencyError, UniTacError
from ..robots.markers import MarkerSet
from ..robots.model import RobotModel
from ..types import ContactEstimate, FloatArray, JointFrame, Marker, SurfacePoint, TouchEvent
from . import _colors as C
from ._geometry import (
    GeomShape,
    LinkPoses,
    cylinder_mesh,
    force_arrow,
    quat_to_mat,
    robot_shapes,
)
from ._slot import LatestValue
from ._trace import TorqueTrace
from .eval_view import EvalView
from .panels import OPERATOR_COMMANDS, PANELS, Panel, PanelContext, ViewMode, view_mode

if TYPE_CHECKING:
    import viser

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080
MAX_RATE_HZ = 30.0
#: ambient light intensity beside viser's default directional lights
AMBIENT_LIGHT = 1.5
#: surface samples behind the touched-region highlight (all regions together)
REGION_SAMPLES = 3000
#: half thickness of a marker sticker [m]
MARKER_THICKNESS_M = 0.0015
#: length of the pin that marks the collection target [m]
TARGET_PIN_M = 0.10


@dataclass(frozen=True)
class TargetState:
    """What the toucher is asked to touch now.

    point: the target surface point (a marker's, or a non-marker point), None for hands off;
    label: its name on the robot ("#12", "point 3"); index/total: place in the protocol;
    prompt: a line for the operator; done: ids of markers already recorded.
    """

    point: SurfacePoint | None
    label: str = ""
    index: int | None = None
    total: int | None = None
    prompt: str = ""
    done: frozenset[int] = field(default_factory=frozenset)


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "_-." else "_" for ch in name) or "_"


class Viewer:
    """A web viewer of one robot (viser server on `host`:`port`).

    robot: the model to draw; markers: marker set shown as dots on the surface;
    mode: which panel to show (a `ViewMode` or its name): "browse" (joint sliders), "collect"
    (target, record/next/redo), "live" (estimate, touch events, torque traces) or "eval"
    (accuracy curve, error heat), each a class of `unitac.viewer.panels`;
    host/port: where to listen (127.0.0.1 by default; port 0 picks a free port; a busy port is
    replaced by the next free one); rate_hz: drawing rate, at most 30 Hz; robot_color: one RGB
    colour (0..255) for every geom instead of the model's; geoms: "auto", "visual" or
    "collision" (see `robot_shapes`); marker_size: marker dot diameter [m];
    show_marker_ids: label markers with their ids (default: when there are at most 80);
    torque_window_s: history of the torque traces [s]; force_m_per_n: length of the force
    arrow per newton of the estimate's ``force`` [m/N]; shadows: cast shadows (off renders
    faster in software WebGL); clock: monotonic time source [s];
    start: start the drawing thread now (else call `step()` yourself).

    Thread safety: every ``update_*``/``set_*``/``add_*`` method may be called from any thread
    and returns at once. All browser traffic happens on the viewer's thread (or in `step`).
    """

    def __init__(
        self,
        robot: RobotModel,
        *,
        markers: MarkerSet | None = None,
        mode: str = "browse",
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        rate_hz: float = MAX_RATE_HZ,
        title: str | None = None,
        robot_color: tuple[int, int, int] | None = None,
        geoms: str = "auto",
        marker_size: float = 0.03,
        show_marker_ids: bool | None = None,
        torque_window_s: float = 10.0,
        force_m_per_n: float = 0.01,
        shadows: bool = True,
        clock: Callable[[], float] = time.monotonic,
        start: bool = True,
        verbose: bool = False,
    ) -> None:
        self.mode: ViewMode = view_mode(mode)
        _check_options(rate_hz=rate_hz, port=port, force_m_per_n=force_m_per_n)
        if markers is not None:
            _check_markers(robot, markers)
        try:
            import viser
        except ImportError:  # pragma: no cover - viser is installed in CI
            raise DependencyError("viser", "viewer") from None

        self.robot = robot
        self.period = 1.0 / float(rate_hz)
        self.clock = clock
        #: ticks that took longer than one period
        self.overruns = 0
        #: ticks drawn so far
        self.frames_drawn = 0
        self._robot = robot.copy()  # own scratch data: sampling runs on the viewer's thread
        self._marker_size = float(marker_size)
        self.force_m_per_n = float(force_m_per_n)
        #: the force arrow drawn now: (2, 3) tail and tip [m] base frame, None when hidden
        self.force_arrow: FloatArray | None = None
        #: what the panel calls the arrow's force (e.g. when it is not an estimate)
        self.force_label = "force"
        self._init_inputs(torque_window_s=torque_window_s)
        # viser prints its own banner; the caller prints `url` (verbose=True keeps viser's)
        with contextlib.nullcontext() if verbose else contextlib.redirect_stdout(io.StringIO()):
            self._server = viser.ViserServer(
                host=host, port=port, label=title or f"UniTac · {robot.name}", verbose=verbose
            )
        self._shadows = bool(shadows)
        self._init_scene(
            geoms=geoms, robot_color=robot_color, markers=markers, show_marker_ids=show_marker_ids
        )
        self.panel: Panel = self._build_gui()
        if markers is not None:
            self.set_markers(markers)
        self._q.put(robot.home.copy())

        self._stop = threading.Event()
        self._lock = threading.Lock()  # only the viewer's own threads (tick vs. step) take it
        self._thread: threading.Thread | None = None
        self.step()
        if start:
            self._thread = threading.Thread(target=self._run, name="unitac-viewer", daemon=True)
            self._thread.start()

    def _init_inputs(self, *, torque_window_s: float) -> None:
        """The producer side: latest-value slots and bounded queues (any thread writes)."""
        self._q = LatestValue[FloatArray]()
        self._estimate = LatestValue[ContactEstimate | None]()
        self._target = LatestValue[TargetState]()
        self._markers = LatestValue[MarkerSet]()
        self._eval = LatestValue[EvalView]()
        self._events: collections.deque[TouchEvent] = collections.deque(maxlen=12)
        self._events_count = 0
        self._events_drawn = 0
        self.torque = TorqueTrace(self.robot.n, window_s=torque_window_s)
        self._torque_drawn = -1
        self.commands: queue.Queue[str] = queue.Queue()
        self._command_listeners: list[Callable[[str], None]] = []

    def _init_scene(
        self,
        *,
        geoms: str,
        robot_color: tuple[int, int, int] | None,
        markers: MarkerSet | None,
        show_marker_ids: bool | None,
    ) -> None:
        """The scene, sent once: lights, robot meshes, ground, camera; the drawing state of
        markers, target, region highlight, estimate and force arrow."""
        robot = self.robot
        self._server.gui.configure_theme(show_share_button=False, brand_color=(40, 110, 230))
        self._server.scene.set_up_direction("+z")
        # plain lights instead of an environment map: colours stay saturated and software
        # WebGL (headless browsers, no GPU) renders in seconds instead of tens of seconds
        self._server.scene.configure_environment_map(None)
        self._server.scene.add_light_ambient("/lights/ambient", intensity=AMBIENT_LIGHT)
        if not self._shadows:
            self._server.scene.configure_default_lights(cast_shadow=False)
        self._shapes = robot_shapes(robot, geoms=geoms, color=robot_color)
        links = {s.link for s in self._shapes} | set(robot.links)
        if markers is not None:
            links |= {mk.link for mk in markers}
        self._links = tuple(sorted(links))
        self._poses = LinkPoses(self._robot, self._links)
        self._frames: dict[str, viser.FrameHandle] = {}
        self._geom_handles: dict[int, viser.MeshHandle] = {}
        self._build_scene(robot.home)
        self._marker_set: MarkerSet | None = None
        self._marker_clouds: dict[str, tuple[viser.BatchedMeshHandle, list[int]]] = {}
        disc = cylinder_mesh(self._marker_size / 2, MARKER_THICKNESS_M, segments=20)
        self._disc = (disc[0].astype(np.float32), disc[1].astype(np.uint32))
        self._marker_labels: list[viser.LabelHandle] = []
        self._show_ids = show_marker_ids
        self._target_handles: list[Any] = []
        self._done: frozenset[int] = frozenset()
        self._marker_heat: dict[int, tuple[int, int, int]] = {}
        self._eval_view: EvalView | None = None
        self._region_clouds: dict[str, list[viser.PointCloudHandle]] = {}
        self._region_shown: str | None = None
        self._region_wanted: str | None = None
        self._region_samples: dict[str, dict[str, NDArray[np.float32]]] | None = None
        if PANELS[self.mode].highlights_regions:
            # not a daemon: the interpreter waits for it (about a second of MuJoCo work) at
            # exit, instead of tearing down under it (a candidate cause of the test suite's
            # teardown segfault: three of these were still running when the suite finished)
            threading.Thread(
                target=self._sample_regions, name="unitac-viewer-regions", daemon=False
            ).start()
        self._est_handle = self._server.scene.add_icosphere(
            "/robot/estimate",
            radius=0.025,
            color=C.EST_LOW_RGB,
            subdivisions=3,
            visible=False,
            cast_shadow=False,
        )
        self._force_handle: Any = None

    # -- where -------------------------------------------------------------------------------
    @property
    def host(self) -> str:
        return str(self._server.get_host())

    @property
    def port(self) -> int:
        return int(self._server.get_port())

    @property
    def url(self) -> str:
        """http://host:port/ the browser should open."""
        return f"http://{self.host}:{self.port}/"

    def pixel_of(
        self, p_base: Sequence[float] | FloatArray, *, width: int, height: int
    ) -> tuple[float, float]:
        """Where a point of the base frame [m] appears in a fresh browser page of `width` x
        `height` pixels (the initial camera: pinhole, vertical fov `camera_fov`): (u, v) [px],
        u to the right, v down from the top-left corner."""
        fwd = self.camera_look_at - self.camera_position
        fwd = fwd / np.linalg.norm(fwd)
        right = np.cross(fwd, np.array([0.0, 0.0, 1.0]))
        right /= np.linalg.norm(right)
        up = np.cross(right, fwd)
        d = np.asarray(p_base, dtype=np.float64) - self.camera_position
        z = float(d @ fwd)
        if z <= 0:
            raise ConfigError("point is behind the camera")
        f = (height / 2) / np.tan(self.camera_fov / 2)
        return width / 2 + f * float(d @ right) / z, height / 2 - f * float(d @ up) / z

    @property
    def server(self) -> viser.ViserServer:
        """The underlying viser server (for additions this class does not offer)."""
        return self._server

    # -- producers: any thread, never block ------------------------------------------------------
    def update_q(self, q: Sequence[float] | FloatArray) -> None:
        """Draw the robot at joint positions q, (n,) [rad], declared order."""
        qa = np.asarray(q, dtype=np.float64)
        if qa.shape != (self.robot.n,):
            raise ConfigError(
                f"q has shape {qa.shape}, expected ({self.robot.n},) for robot {self.robot.name!r}"
            )
        self._q.put(qa)

    def update_frame(self, frame: JointFrame) -> None:
        """A frame of any source: q draws the robot, tau feeds the torque traces."""
        self.update_q(frame.q)
        self.torque.push(frame.t, frame.tau)

    def update_estimate(self, estimate: ContactEstimate | None) -> None:
        """The newest contact estimate (p_contact in the base frame [m]); None hides it."""
        self._estimate.put(estimate)

    def add_event(self, event: TouchEvent) -> None:
        """A touch event (start / move / end / stale) for the recent-events list."""
        self._events.append(event)
        self._events_count += 1

    def set_torque_reference(
        self,
        tau_ref: Sequence[float] | FloatArray,
        scale: Sequence[float] | FloatArray | None = None,
    ) -> None:
        """No-contact torques (n,) [Nm] the traces subtract; optional fixed scale (n,) [Nm]."""
        self.torque.set_reference(tau_ref, scale)

    def set_markers(self, markers: MarkerSet) -> None:
        """Replace the marker set drawn on the robot."""
        _check_markers(self.robot, markers)
        self._markers.put(markers)

    def set_target(
        self,
        target: Marker | SurfacePoint | None,
        *,
        label: str | None = None,
        index: int | None = None,
        total: int | None = None,
        prompt: str = "",
    ) -> None:
        """Show the current collection target as a red pin with its label and region.

        target: a marker (label "#id"), a surface point (label `label`, default "point"), or
        None (hands off: no pin); index/total: place in the protocol (0-based index).
        """
        prev = self._target.peek() or TargetState(None)
        if isinstance(target, Marker):
            point: SurfacePoint | None = target.point
            name = label or f"#{target.id}"
        else:
            point, name = target, label or ("point" if target is not None else "")
        if point is not None:
            try:
                self.robot.body_id(point.link)
            except UniTacError:
                raise ConfigError(
                    f"target is on link {point.link!r}, which robot {self.robot.name!r} does "
                    f"not have; touchable links: {', '.join(self.robot.links)}"
                ) from None
        self._target.put(
            replace(prev, point=point, label=name, index=index, total=total, prompt=prompt)
        )

    def mark_recorded(self, marker_id: int) -> None:
        """Colour a marker as recorded (green)."""
        prev = self._target.peek() or TargetState(None)
        self._target.put(replace(prev, done=prev.done | {marker_id}))

    def set_prompt(self, prompt: str) -> None:
        """Replace the collection prompt line (keeps the target)."""
        prev = self._target.peek() or TargetState(None)
        self._target.put(replace(prev, prompt=prompt))

    def show_eval(self, view: EvalView) -> None:
        """Draw evaluation results: accuracy-vs-ε curves and error heat on the markers."""
        self._eval.put(view)

    # -- operator controls (collection) ----------------------------------------------------------
    def next_command(self, timeout: float | None = None) -> str | None:
        """The next button the operator pressed ("record", "next", "redo", "quit"), waiting up to
        `timeout` seconds (None: wait forever; 0: do not wait); None if none came."""
        try:
            if timeout == 0:
                return self.commands.get_nowait()
            return self.commands.get(timeout=timeout)
        except queue.Empty:
            return None

    def on_command(self, listener: Callable[[str], None]) -> None:
        """Also call `listener(command)` (on a viser thread) when a control is pressed."""
        self._command_listeners.append(listener)

    def press(self, command: str) -> None:
        """Emit an operator command as if its button was pressed (tests, keyboard bridges)."""
        if command not in OPERATOR_COMMANDS:
            raise ConfigError(
                f"unknown operator command {command!r}; valid: {', '.join(OPERATOR_COMMANDS)}"
            )
        self.commands.put(command)
        for listener in list(self._command_listeners):
            listener(command)

    # -- lifecycle ---------------------------------------------------------------------------
    def close(self) -> None:
        """Stop drawing and shut the server down (safe to call twice)."""
        if self._stop.is_set():
            return
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._server.stop()

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def wait_until_drawn(self, *, frames: int = 2, timeout: float = 5.0) -> bool:
        """Block until `frames` more ticks were drawn (tests / scripts); False on timeout."""
        goal = self.frames_drawn + frames
        end = time.monotonic() + timeout
        while self.frames_drawn < goal:
            if time.monotonic() > end:
                return False
            time.sleep(self.period / 4)
        return True

    def _run(self) -> None:
        next_t = self.clock()
        while not self._stop.is_set():
            # the torque plot is the heaviest message: every third tick (10 Hz at 30 Hz)
            self._tick(plots=self.frames_drawn % 3 == 0)
            next_t += self.period
            now = self.clock()
            if now > next_t:
                # late: count it and start the schedule again from now instead of bursting
                self.overruns += 1
                next_t = now
            else:
                self._stop.wait(next_t - now)

    # -- drawing (viewer thread) -------------------------------------------------------------
    def step(self) -> None:
        """Draw whatever changed since the last tick (plots included)."""
        self._tick(plots=True)

    def _tick(self, *, plots: bool) -> None:
        with self._lock:
            with self._server.atomic():
                self._draw_markers()
                self._draw_q()
                self._draw_target()
                self._draw_estimate()
                if self._region_wanted != self._region_shown:  # samples became ready
                    self._show_region(self._region_wanted)
                self._draw_events()
                self._draw_eval()
                if plots and self.panel.shows_torque:
                    self._draw_torque()
            self.frames_drawn += 1

    def _build_scene(self, q_home: FloatArray) -> None:
        sc = self._server.scene
        sc.add_frame("/robot", show_axes=False)
        for link in self._links:
            self._frames[link] = sc.add_frame(f"/robot/{_safe(link)}", show_axes=False)
        for s in self._shapes:
            self._geom_handles[s.geom_id] = sc.add_mesh_simple(
                f"/robot/{_safe(s.link)}/geom{s.geom_id}",
                vertices=s.vertices.astype(np.float32),
                faces=s.faces.astype(np.uint32),
                color=s.rgb,
                opacity=None if s.opacity >= 1.0 else s.opacity,
                flat_shading=s.flat,
                wxyz=s.wxyz,
                position=s.position,
                cast_shadow=self._shadows,
                receive_shadow=self._shadows,
            )
        lo, hi = _shape_bounds(self._shapes, self._poses, q_home)
        centre = (lo + hi) / 2
        radius = max(float(np.linalg.norm(hi - lo)) / 2, 0.2)
        sc.add_grid(
            "/ground",
            width=4 * radius,
            height=4 * radius,
            cell_size=0.1,
            section_size=0.5,
            position=(centre[0], centre[1], lo[2]),
        )
        view_dir = np.array([1.0, -1.4, 0.8])
        view_dir /= np.linalg.norm(view_dir)
        self.camera_look_at = centre
        self.camera_position = centre + view_dir * radius * 1.8
        cam = self._server.initial_camera
        cam.look_at = tuple(self.camera_look_at)
        cam.position = tuple(self.camera_position)
        cam.up = (0.0, 0.0, 1.0)
        self.camera_fov = float(cam.fov)

    def _build_gui(self) -> Panel:
        """The title line, then the panel of this mode (its widgets in the GUI)."""
        gui = self._server.gui
        r = self.robot
        gui.add_markdown(f"**{r.name}** · {r.n} joints · {self.mode} view")
        ctx = PanelContext(
            robot=r,
            update_q=self.update_q,
            press=self.press,
            rezero_torque=self.torque.rezero,
            show_marker_ids=self._show_marker_ids,
        )
        return PANELS[self.mode](gui, ctx)

    def _show_marker_ids(self, visible: bool) -> None:
        for lab in self._marker_labels:
            lab.visible = visible

    @property
    def _gui(self) -> Mapping[str, Any]:
        """The panel's value widgets by name (see `Panel.widgets`)."""
        return self.panel.widgets()

    def _draw_q(self) -> None:
        q = self._q.take()
        if q is None:
            return
        wxyz, pos = self._poses.poses(q)
        for k, link in enumerate(self._links):
            h = self._frames[link]
            h.wxyz = wxyz[k]
            h.position = pos[k]

    def _draw_markers(self) -> None:
        ms = self._markers.take()
        if ms is None:
            return
        sc = self._server.scene
        for cloud, _ in self._marker_clouds.values():
            cloud.remove()
        for lab in self._marker_labels:
            lab.remove()
        self._marker_clouds.clear()
        self._marker_labels.clear()
        self._marker_set = ms
        show_ids = self._show_ids if self._show_ids is not None else len(ms) <= 80
        by_link: dict[str, list[Marker]] = {}
        for mk in ms:
            by_link.setdefault(mk.link, []).append(mk)
        for link, mks in by_link.items():
            # round stickers lying on the surface, like the paper's physical markers
            pts = np.array(
                [mk.point.p_link + MARKER_THICKNESS_M * mk.point.normal_link for mk in mks],
                dtype=np.float32,
            )
            quats = np.zeros((len(mks), 4))
            for k, mk in enumerate(mks):
                mujoco.mju_quatZ2Vec(quats[k], np.asarray(mk.point.normal_link, dtype=np.float64))
            cloud = sc.add_batched_meshes_simple(
                f"/robot/{_safe(link)}/markers",
                vertices=self._disc[0],
                faces=self._disc[1],
                batched_wxyzs=quats,
                batched_positions=pts,
                batched_colors=np.tile(np.array(C.MARKER_RGB, dtype=np.uint8), (len(mks), 1)),
                lod="off",
                cast_shadow=False,
                receive_shadow=False,
            )
            self._marker_clouds[link] = (cloud, [mk.id for mk in mks])
            if show_ids:
                for mk in mks:
                    self._marker_labels.append(
                        sc.add_label(
                            f"/robot/{_safe(link)}/marker_ids/{mk.id}",
                            str(mk.id),
                            # a little off the surface, so the depth test keeps it in front
                            position=mk.point.p_link + 0.012 * mk.point.normal_link,
                            font_screen_scale=0.6,
                            anchor="bottom-left",
                            depth_test=True,  # ids of markers on the far side stay hidden
                        )
                    )
        self._apply_heat()
        self._recolour_markers()
        self.panel.show_markers(ms)

    def _recolour_markers(self) -> None:
        for cloud, ids in self._marker_clouds.values():
            cols = np.empty((len(ids), 3), dtype=np.uint8)
            for k, mid in enumerate(ids):
                if mid in self._done:
                    cols[k] = C.DONE_RGB
                elif mid in self._marker_heat:
                    cols[k] = self._marker_heat[mid]
                else:
                    cols[k] = C.MARKER_RGB
            cloud.batched_colors = cols

    def _draw_target(self) -> None:
        st = self._target.take()
        if st is None:
            return
        sc = self._server.scene
        if st.done != self._done:
            self._done = st.done
            self._recolour_markers()
        sp = st.point
        for h in self._target_handles:
            h.remove()
        self._target_handles = []
        if sp is not None:
            # a red pin standing out of the surface along the normal, so a target on the far
            # side still shows; the label sits on the pin's head
            base = f"/robot/{_safe(sp.link)}/target"
            p = sp.p_link + 0.002 * sp.normal_link
            tip = p + TARGET_PIN_M * sp.normal_link
            self._target_handles = [
                sc.add_icosphere(
                    f"{base}/dot",
                    radius=max(0.75 * self._marker_size, 0.012),
                    color=C.TARGET_RGB,
                    position=tuple(p),
                    cast_shadow=False,
                ),
                sc.add_line_segments(
                    f"{base}/pin",
                    points=np.array([[p, tip]], dtype=np.float32),
                    colors=C.TARGET_RGB,
                    thickness=0.005,
                ),
                sc.add_icosphere(
                    f"{base}/head",
                    radius=0.012,
                    color=C.TARGET_RGB,
                    position=tuple(tip),
                    cast_shadow=False,
                ),
                sc.add_label(
                    f"{base}/label",
                    f"{st.label} · {sp.region}",
                    position=tuple(tip + 0.015 * sp.normal_link),
                    font_screen_scale=1.2,
                    anchor="bottom-center",
                ),
            ]
        self.panel.show_target(st)

    def _sample_regions(self) -> None:
        """Surface samples of every region, grouped by link (link frame, 3 mm outside), for
        the touched-region highlight. Runs once on its own thread: a few seconds of sampling
        must not stall the drawing."""
        try:
            pts = self._robot.sample_surface(REGION_SAMPLES, rng=np.random.default_rng(7))
        except UniTacError:
            pts = []
        grouped: dict[str, dict[str, list[FloatArray]]] = {}
        for sp in pts:
            grouped.setdefault(sp.region, {}).setdefault(sp.link, []).append(
                sp.p_link + 0.003 * sp.normal_link
            )
        self._region_samples = {
            reg: {link: np.array(ps, dtype=np.float32) for link, ps in by_link.items()}
            for reg, by_link in grouped.items()
        }

    def _region_cloud(self, region: str) -> list[viser.PointCloudHandle] | None:
        """The highlight of a region (created on first use); None while samples are not ready."""
        if region in self._region_clouds:
            return self._region_clouds[region]
        samples = self._region_samples
        if samples is None:
            return None
        handles = [
            self._server.scene.add_point_cloud(
                f"/robot/{_safe(link)}/region_{_safe(region)}",
                points=pts,
                colors=np.array(C.REGION_RGB, dtype=np.uint8),
                point_size=0.012,
                point_shape="circle",
                point_shading="flat",
                visible=False,
            )
            for link, pts in samples.get(region, {}).items()
        ]
        self._region_clouds[region] = handles
        return handles

    def _show_region(self, region: str | None) -> None:
        if region == self._region_shown:
            return
        if self._region_shown is not None:
            for h in self._region_clouds.get(self._region_shown, []):
                h.visible = False
        if region is not None:
            cloud = self._region_cloud(region)
            if cloud is None:  # samples still being drawn: try again with the next estimate
                self._region_shown = None
                return
            for h in cloud:
                h.visible = True
        self._region_shown = region

    def _draw_estimate(self) -> None:
        changed, est = self._estimate.poll()
        if not changed:
            return
        if est is None:
            self._est_handle.visible = False
            self._region_wanted = None
            self._show_region(None)
            self.panel.show_estimate(None, force=None, force_label=self.force_label)
            return
        p = float(np.clip(est.in_contact, 0.0, 1.0))
        self._est_handle.position = np.asarray(est.p_contact, dtype=np.float64)
        self._est_handle.color = C.probability_rgb(p)
        self._est_handle.visible = True
        self._region_wanted = est.region if p >= 0.5 else None
        self._show_region(self._region_wanted)
        force = est.force if p >= 0.5 else None
        self._draw_force(est.p_contact, force)
        self.panel.show_estimate(est, force=force, force_label=self.force_label)

    def _draw_force(self, p_contact: FloatArray, force: FloatArray | None) -> None:
        """The estimated force as an arrow ending at the contact (hidden without one)."""
        arrow = None if force is None else force_arrow(p_contact, force, m_per_n=self.force_m_per_n)
        self.force_arrow = arrow
        if arrow is None:
            if self._force_handle is not None:
                self._force_handle.visible = False
            return
        # viser arrows take their points only when added: re-adding the node replaces it
        self._force_handle = self._server.scene.add_arrows(
            "/robot/force",
            points=arrow[None].astype(np.float32),
            colors=C.FORCE_RGB,
            shaft_radius=0.012,
            head_radius=0.03,
            head_length=0.06,
        )

    def _draw_events(self) -> None:
        if self._events_count == self._events_drawn or not self.panel.shows_events:
            return
        self._events_drawn = self._events_count
        self.panel.show_events(list(self._events)[-8:])

    def _draw_torque(self) -> None:
        if self.torque.version == self._torque_drawn:
            return
        self._torque_drawn = self.torque.version
        t, dtau = self.torque.arrays(max_points=300)
        if t.size < 2:
            return
        self.panel.show_torque(t, dtau)

    def _draw_eval(self) -> None:
        ev = self._eval.take()
        if ev is None:
            return
        self.panel.show_eval(ev)
        self._eval_view = ev
        self._apply_heat()

    def _apply_heat(self) -> None:
        """Marker colours from the evaluation: own error, else the error of the marker's region."""
        ev, ms = self._eval_view, self._marker_set
        if ev is None or ms is None:
            return
        ids, errs = [], []
        for mk in ms:
            err = ev.marker_error_m.get(mk.id, ev.region_error_m.get(mk.region))
            if err is not None:
                ids.append(mk.id)
                errs.append(err)
        if not ids:
            return
        e = np.array(errs, dtype=np.float64)
        finite = e[np.isfinite(e)]
        # relative heat: the best marker blue, the worst red (the legend gives the range)
        vmin = float(finite.min()) if finite.size else 0.0
        vmax = float(finite.max()) if finite.size else 1.0
        if vmax - vmin < 1e-6:
            vmin, vmax = 0.0, max(vmax, 1e-3)
        cols = C.heat_rgb(e, vmin=vmin, vmax=vmax)
        self._marker_heat = {
            i: (int(c[0]), int(c[1]), int(c[2])) for i, c in zip(ids, cols, strict=True)
        }
        self._recolour_markers()
        self.panel.show_heat_legend(ev, vmin_m=vmin, vmax_m=vmax)


def _check_options(*, rate_hz: float, port: int, force_m_per_n: float) -> None:
    """Raise ConfigError for a drawing rate, port or force-arrow scale out of range."""
    if not 0.0 < rate_hz <= MAX_RATE_HZ:
        raise ConfigError(f"viewer rate_hz must be in (0, {MAX_RATE_HZ:g}] Hz, got {rate_hz}")
    if not 0 <= port <= 65535:
        raise ConfigError(f"port must be in 0..65535, got {port}")
    if not (np.isfinite(force_m_per_n) and force_m_per_n > 0):
        raise ConfigError(f"force_m_per_n must be > 0 [m/N], got {force_m_per_n}")


def _check_markers(robot: RobotModel, markers: MarkerSet) -> None:
    for mk in markers:
        try:
            robot.body_id(mk.link)
        except UniTacError:
            raise ConfigError(
                f"marker {mk.id} is on link {mk.link!r}, which robot {robot.name!r} does not have; "
                f"touchable links: {', '.join(robot.links)}"
            ) from None


def _shape_bounds(
    shapes: Sequence[GeomShape], poses: LinkPoses, q: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Axis-aligned bounds (lo, hi) of every drawn vertex at configuration q [m]."""
    if not shapes:
        return np.full(3, -0.5), np.full(3, 0.5)
    wxyz, pos = poses.poses(q)
    index = {link: k for k, link in enumerate(poses.links)}
    pts = []
    for s in shapes:
        k = index[s.link]
        r_bl, p_bl = quat_to_mat(wxyz[k]), pos[k]
        v = s.vertices @ quat_to_mat(s.wxyz).T + s.position
        pts.append(v @ r_bl.T + p_bl)
    allp = np.concatenate(pts)
    return allp.min(axis=0), allp.max(axis=0)
