"""The browser viewer: a :class:`~pushtrack.viewer.scene.ViewerScene` drawn with viser, with a timeline.

viser's callbacks run on its thread pool; they only read the scene's numpy arrays and move viser handles
(no pybullet anywhere in the viewer: the arm is placed by the numpy kinematics of sim.katana). A live run
(pushtrack/viewer/live.py) fills the scene's arrays on its own thread and calls :meth:`SceneViewer.show_live`.
Quaternions are x, y, z, w everywhere else in pushtrack; :func:`viser_pose` is the one place they
become viser's w, x, y, z.
"""

from __future__ import annotations

import errno
import logging
import signal
import socket
import threading
import time
from dataclasses import dataclass

import numpy as np
import viser
import viser.uplot

from predictors.errors import BadInput
from predictors.se3 import pq_from_transform
from pushtrack.viewer.scene import (PREDICTION_COLOR, ViewerScene, overlay_segmentation, particle_colors)

SPEEDS = ("0.25", "0.5", "1", "2", "4")  # multiples of real time
SAMPLE_GHOSTS = 20  # at most this many sampled objects drawn at the current step
ESTIMATE_OPACITY = 0.75
SAMPLE_COLOR = tuple(int(0.45 * c + 0.55 * 255) for c in PREDICTION_COLOR)  # a faint prediction green
# the browser's first view: VIEW_DISTANCE metres from the object's start, VIEW_ELEVATION above the table,
# turned VIEW_AZIMUTH_OFFSET from the recording camera about the vertical
VIEW_DISTANCE, VIEW_ELEVATION, VIEW_AZIMUTH_OFFSET, VIEW_FOV = 1.0, np.radians(40.0), np.radians(45.0), np.radians(50.0)
GROW_INTERVAL = 0.25  # seconds: a live run resends the growing centre paths and plots at most this often
CONFIDENCE_COLOR, ESS_COLOR = (90, 90, 90), (150, 60, 200)


def viser_pose(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A pose as viser wants it: the one conversion from our x, y, z, w quaternions to viser's w, x, y, z.

    Args:
        T: array, shape (..., 4, 4).

    Returns:
        wxyz: array, shape (..., 4). position: array, shape (..., 3).
    """
    p, q_xyzw = pq_from_transform(T)
    return np.concatenate([q_xyzw[..., 3:], q_xyzw[..., :3]], axis=-1), p


def _slug(name: str) -> str:
    return name.replace(" ", "_")


def _known(T: np.ndarray) -> np.ndarray:
    """Which poses a run has reached: array, shape (...), bool, of poses, array, shape (..., 4, 4)."""
    return np.isfinite(T).all(axis=(-2, -1))


def path_segments(p_world: np.ndarray) -> np.ndarray:
    """The segments of a path, array, shape (..., T, 2, 3), float32, from its points, array, shape (..., T+1, 3).

    Points not yet reached (NaN) take the last point reached, so their segments have no length: a live path keeps
    its shape (only its points are sent again) while it grows.
    """
    p = np.asarray(p_world, dtype=np.float32)
    reached = np.isfinite(p).all(axis=-1)  # (..., T+1)
    steps = np.arange(p.shape[-2])
    last = np.maximum.accumulate(np.where(reached, steps, 0), axis=-1)  # the last step reached, at every step
    p = np.nan_to_num(np.take_along_axis(p, last[..., None], axis=-2))  # a path not started at all: at the origin
    return np.stack([p[..., :-1, :], p[..., 1:, :]], axis=-2)


def fov_aspect(camera) -> tuple[float, float]:
    """Vertical field of view (rad) and aspect (width / height) of a pinhole camera."""
    return 2.0 * float(np.arctan2(camera.height / 2.0, camera.K[1, 1])), camera.width / camera.height


@dataclass(frozen=True)
class View:
    """Where the browser's camera looks from (viser's camera: position, look_at, up, vertical fov).

    Attributes:
        position, look_at, up: arrays, shape (3,), in the world.
        fov: the vertical field of view, radians.
    """

    position: np.ndarray
    look_at: np.ndarray
    up: np.ndarray
    fov: float


def initial_view(scene: ViewerScene) -> View:
    """The browser's first view: the object's start seen from beside the recording camera, so that its
    frustum is in view too (VIEW_DISTANCE from the object, VIEW_ELEVATION above the table)."""
    target = scene.trajectories[0].T_world_object[0, :3, 3] if scene.trajectories else scene.T_world_table[:3, 3]
    azimuth = 0.35
    if scene.camera is not None:
        p_camera = scene.camera.T_world_camera[:3, 3]
        azimuth = float(np.arctan2(p_camera[1] - target[1], p_camera[0] - target[0])) + VIEW_AZIMUTH_OFFSET
    c, e = np.cos(VIEW_ELEVATION), np.sin(VIEW_ELEVATION)
    offset = VIEW_DISTANCE * np.array([c * np.cos(azimuth), c * np.sin(azimuth), e])
    return View(position=target + offset, look_at=np.asarray(target, dtype=float), up=np.array([0.0, 0.0, 1.0]),
                fov=VIEW_FOV)


class SceneViewer:
    """Draws a scene on a viser server and moves it along the timeline.

    Args:
        server: the viser server.
        scene: what to draw.
        live: the scene is being filled by a run (pushtrack/viewer/live.py): the timeline follows the run
            (:meth:`show_live`) until :meth:`finish_live` hands it to the user.

    Attributes:
        step_slider, play, speed: the timeline's controls.
        objects: trajectory name → the handle of its object mesh.
        toggles: layer name → its checkbox.
        plots: plot name (``"E_t"``, ``"confidence"``, ``"ess"``) → its uPlot handle.
    """

    def __init__(self, server: viser.ViserServer, scene: ViewerScene, *, live: bool = False) -> None:
        self.server, self.scene = server, scene
        self.step = 0
        self.live = live
        self._lock = threading.RLock()
        self._grown_at = -np.inf
        self._layers: dict[str, list] = {}  # toggle name → the handles it shows
        server.scene.set_up_direction("+z")
        self._set_initial_camera()
        self._add_static()
        self._add_arm()
        self._add_objects()
        self._add_samples()
        self._add_particles()
        self._add_camera()
        self._add_gui()
        self.set_step(0)

    def _set_initial_camera(self) -> None:
        view = initial_view(self.scene)
        camera = self.server.initial_camera
        camera.look_at = tuple(view.look_at)
        camera.position = tuple(view.position)
        camera.up = tuple(view.up)
        camera.fov = view.fov

    # --- the scene ---------------------------------------------------------------------------------------------
    def _add_static(self) -> None:
        s = self.scene
        wxyz, p = viser_pose(s.T_world_table)
        self.server.scene.add_box("/table", color=s.table_color, dimensions=tuple(s.table_size), wxyz=wxyz,
                                  position=p)

    def _add_primitive(self, name: str, kind: str, size, color, T: np.ndarray | None = None):
        wxyz, p = viser_pose(np.eye(4) if T is None else T)
        if kind == "box":
            return self.server.scene.add_box(name, color=color, dimensions=tuple(size), wxyz=wxyz, position=p)
        if kind == "cylinder":
            return self.server.scene.add_cylinder(name, radius=size[0], height=size[1], color=color, wxyz=wxyz,
                                                  position=p)
        return self.server.scene.add_icosphere(name, radius=size[0], color=color, wxyz=wxyz, position=p)

    def _add_arm(self) -> None:
        s = self.scene
        self.links: dict[str, viser.FrameHandle] = {}
        if s.T_world_links:
            for link in s.T_world_links:
                self.links[link] = self.server.scene.add_frame(f"/arm/{link}", show_axes=False)
            for i, shape in enumerate(s.arm_shapes):
                self._add_primitive(f"/arm/{shape.link}/shape{i}", shape.kind, shape.size, shape.color,
                                    shape.T_link_shape)
            return
        # no joints.txt: only the finger, from finger.txt
        f, color = s.finger, (200, 200, 190)
        self.links["finger"] = self.server.scene.add_frame("/arm/finger", show_axes=False)
        if f.shape == "sphere_rod":
            self._add_primitive("/arm/finger/tip", "sphere", (f.tip_radius,), color)
            T_rod = np.eye(4)
            T_rod[2, 3] = f.rod_length / 2
            self._add_primitive("/arm/finger/rod", "cylinder", (f.rod_radius, f.rod_length), color, T_rod)
        else:
            self._add_primitive("/arm/finger/probe", "cylinder", (f.radius, f.length), color)

    def _link_poses(self, k: int) -> dict[str, np.ndarray]:
        s = self.scene
        return {name: T[k] for name, T in s.T_world_links.items()} or {"finger": s.T_world_finger[k]}

    def _add_objects(self) -> None:
        mesh = self.scene.trial.mesh
        vertices, faces = np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.uint32)
        self.objects: dict[str, viser.MeshHandle] = {}
        self.paths: dict[str, viser.LineSegmentsHandle] = {}
        for tr in self.scene.trajectories:
            # estimates are a little transparent: where one coincides with the ground truth, both stay visible
            self.objects[tr.name] = self.server.scene.add_mesh_simple(
                f"/objects/{_slug(tr.name)}", vertices, faces, color=tr.color, flat_shading=True,
                opacity=None if tr.name == "ground truth" else ESTIMATE_OPACITY)
            self.paths[tr.name] = self.server.scene.add_line_segments(
                f"/paths/{_slug(tr.name)}", path_segments(tr.T_world_object[:, :3, 3]), tr.color,
                thickness=2.0, thickness_units="screen")

    def _add_samples(self) -> None:
        self.sample_paths = self.sample_ghosts = None
        samples = self.scene.samples
        if samples is None:
            return
        segments = path_segments(samples[:, :, :3, 3]).reshape(-1, 2, 3)
        self.sample_paths = self.server.scene.add_line_segments("/samples/paths", segments, SAMPLE_COLOR, thickness=1.0,
                                                                thickness_units="screen")
        mesh = self.scene.trial.mesh
        self._ghost_index = np.linspace(0, len(samples) - 1, min(SAMPLE_GHOSTS, len(samples))).round().astype(int)
        wxyz, p = viser_pose(samples[self._ghost_index, 0])
        self.sample_ghosts = self.server.scene.add_batched_meshes_simple(
            "/samples/ghosts", np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.uint32),
            batched_wxyzs=wxyz, batched_positions=p, batched_colors=PREDICTION_COLOR, wireframe=True,
            opacity=0.5)  # wireframes: many coinciding ghosts must not hide the objects inside them

    def _add_particles(self) -> None:
        self.particles = None
        s = self.scene
        if s.particles is not None:
            self.particles = self.server.scene.add_point_cloud(
                "/particles", np.nan_to_num(s.particles[0]), particle_colors(s.particle_weights[0]), point_size=0.003,
                precision="float32")

    def _add_camera(self) -> None:
        self.frustum = None
        camera = self.scene.camera
        if camera is None:
            return
        fov, aspect = fov_aspect(camera)
        wxyz, p = viser_pose(camera.T_world_camera)  # viser's frustums use the OpenCV camera convention too
        image = None if self.scene.frames is None else self.scene.frames[0]
        self.frustum = self.server.scene.add_camera_frustum("/camera", fov=fov, aspect=aspect, scale=0.08,
                                                            thickness=0.002, image=image, color=(60, 60, 60), wxyz=wxyz, position=p)

    # --- the controls -------------------------------------------------------------------------------------------
    def _add_gui(self) -> None:
        gui, s = self.server.gui, self.scene
        with gui.add_folder("Timeline"):
            self.step_slider = gui.add_slider("step", min=0, max=s.steps, step=1, initial_value=0,
                                              disabled=self.live)
            self.play = gui.add_checkbox("play", initial_value=False, disabled=self.live)
            self.speed = gui.add_dropdown("speed (x real time)", SPEEDS, initial_value="1")
            self.status = gui.add_markdown("")
        self.step_slider.on_update(lambda _: self.set_step(int(self.step_slider.value)))

        self.toggles: dict[str, viser.GuiInputHandle] = {}
        with gui.add_folder("Layers"):
            for tr in s.trajectories:
                self._toggle(tr.name, [self.objects[tr.name]])
            if self.sample_ghosts is not None:
                self._toggle("samples", [self.sample_ghosts])
            self._toggle("paths of the centres", [*self.paths.values(), *filter(None, [self.sample_paths])])
            if self.particles is not None:
                self._toggle("particles", [self.particles])
            self._toggle("arm", list(self.links.values()))
            if self.frustum is not None:
                self._toggle("camera", [self.frustum])
                if s.segmentation is not None and s.frames is not None:
                    self._toggle("segmentation", [], on_change=self._show_frame)
        self.plots: dict[str, viser.GuiUplotHandle] = {}
        self._add_error_plot()
        self._add_filter_plots()

    def _toggle(self, name: str, handles: list, on_change=None) -> None:
        box = self.server.gui.add_checkbox(name, initial_value=True)
        self._layers[name] = handles

        def update(_) -> None:
            with self._lock:
                self._refresh_visibility()
                if on_change is not None:
                    on_change()

        box.on_update(update)
        self.toggles[name] = box

    def _refresh_visibility(self) -> None:
        """Each handle shown when its layer is ticked and, for what a live run fills, the run has reached it."""
        s, k = self.scene, self.step
        reached = {tr.name: bool(_known(tr.T_world_object[k])) for tr in s.trajectories}
        if self.particles is not None:
            reached["particles"] = bool(np.isfinite(s.particles[k]).all())
        for name, handles in self._layers.items():
            on = self.toggles[name].value and reached.get(name, True)
            for handle in handles:
                if handle.visible != on:
                    handle.visible = on

    def _curves(self, k: int | None = None) -> tuple[list[tuple], list[tuple]]:
        """The plots' curves up to step ``k`` (default: all): E_t's and the filter's, (name, values, color)."""
        s = self.scene
        end = None if k is None else k + 1
        errors = [(tr.name, 1000.0 * tr.error[:end], tr.color) for tr in s.trajectories if tr.error is not None]
        if s.sample_error is not None:
            known = np.isfinite(s.sample_error[:, :end])
            total = np.where(known, s.sample_error[:, :end], 0.0).sum(axis=0)
            with np.errstate(invalid="ignore", divide="ignore"):
                errors.append(("samples (mean)", 1000.0 * total / known.sum(axis=0), SAMPLE_COLOR))
        filt = []
        if s.confidence is not None:
            filt = [("confidence", s.confidence[:end], CONFIDENCE_COLOR), ("ess", s.ess[:end], ESS_COLOR)]
        return errors, filt

    def _add_error_plot(self) -> None:
        errors, _ = self._curves(0 if self.live else None)
        if not errors:
            return
        with self.server.gui.add_folder("E_t [mm]"):
            self.plots["E_t"] = self._uplot(errors, "E_t (eq. 21) against the ground truth", 0 if self.live else None)

    def _add_filter_plots(self) -> None:
        _, filt = self._curves(0 if self.live else None)
        if not filt:
            return
        labels = {"confidence": "confidence (best particle's IoU)", "ess": "effective sample size"}
        with self.server.gui.add_folder("Filter"):
            for curve in filt:
                self.plots[curve[0]] = self._uplot([curve], labels[curve[0]], 0 if self.live else None,
                                                   label=labels[curve[0]])

    def _uplot(self, curves: list[tuple], title: str, k: int | None, *, label: str | None = None):
        t = self.scene.t if k is None else self.scene.t[:k + 1]
        return self.server.gui.add_uplot(
            data=(t, *(np.asarray(v, dtype=float) for _, v, _ in curves)),
            series=(viser.uplot.Series(label="t [s]"),
                    *(viser.uplot.Series(label=label or name, stroke="#%02x%02x%02x" % color, width=2)
                      for name, _, color in curves)),
            scales={"x": {"time": False}}, title=title, aspect=1.6)

    def _update_plots(self, k: int | None) -> None:
        t = self.scene.t if k is None else self.scene.t[:k + 1]
        errors, filt = self._curves(k)
        if "E_t" in self.plots:
            self.plots["E_t"].data = (t, *(np.asarray(v, dtype=float) for _, v, _ in errors))
        for name, values, _ in filt:
            self.plots[name].data = (t, np.asarray(values, dtype=float))

    def _update_paths(self) -> None:
        for tr in self.scene.trajectories:
            if tr.name != "ground truth":
                self.paths[tr.name].points = path_segments(tr.T_world_object[:, :3, 3])
        if self.sample_paths is not None:
            self.sample_paths.points = path_segments(self.scene.samples[:, :, :3, 3]).reshape(-1, 2, 3)

    # --- the timeline -------------------------------------------------------------------------------------------
    def _show_frame(self) -> None:
        s, k = self.scene, self.step
        if self.frustum is None or s.frames is None:
            return
        frame = s.frames[k]
        if s.segmentation is not None and self.toggles["segmentation"].value:
            frame = overlay_segmentation(frame, s.segmentation[k])
        self.frustum.image = frame

    def set_step(self, k: int) -> None:
        """Show step ``k``: moves the arm, the objects, the ghosts, the particles and the video frame."""
        s = self.scene
        k = int(np.clip(k, 0, s.steps))
        with self._lock, self.server.atomic():
            self.step = k
            # the arm's links and the objects reached at k, converted in one call
            handles, poses = [], []
            for name, T in self._link_poses(k).items():
                handles.append(self.links[name])
                poses.append(T)
            for tr in s.trajectories:
                if _known(tr.T_world_object[k]):
                    handles.append(self.objects[tr.name])
                    poses.append(tr.T_world_object[k])
            for handle, wxyz, p in zip(handles, *viser_pose(np.stack(poses))):
                handle.wxyz, handle.position = wxyz, p
            if self.sample_ghosts is not None:
                T = s.samples[self._ghost_index, k]
                reached = _known(T)
                wxyz, p = viser_pose(np.where(reached[:, None, None], T, np.eye(4)))
                self.sample_ghosts.batched_wxyzs, self.sample_ghosts.batched_positions = wxyz, p
                self.sample_ghosts.batched_scales = reached.astype(np.float32)  # a sample not drawn yet: no size
            if self.particles is not None and np.isfinite(s.particles[k]).all():
                self.particles.points = s.particles[k]
                self.particles.colors = particle_colors(s.particle_weights[k])
            self._show_frame()
            self._refresh_visibility()
            errors = "".join(f" · {tr.name} E_t = {1000 * tr.error[k]:.1f} mm" for tr in s.trajectories
                             if tr.error is not None and np.isfinite(tr.error[k]))
            self.status.content = f"t = {s.t[k]:.2f} s (step {k} of {s.steps}){errors}"

    def show_live(self, k: int, *, force: bool = False) -> None:
        """A live run has filled step ``k``: show it, and (at most every GROW_INTERVAL, or with ``force``) the
        centre paths and the plots grown to it. Call it from the run's thread."""
        with self._lock:
            if self.step_slider.value != k:
                self.step_slider.value = k  # its callback shows step k
            else:
                self.set_step(k)  # the same step again: the run has filled more of it
            now = time.monotonic()
            if force or now - self._grown_at >= GROW_INTERVAL:
                with self.server.atomic():
                    self._update_paths()
                    self._update_plots(k)
                self._grown_at = now

    def finish_live(self) -> None:
        """The run is over: the whole paths and plots, and the timeline in the user's hands."""
        with self._lock:
            self.live = False
            with self.server.atomic():
                self._update_paths()
                self._update_plots(None)
            self.step_slider.disabled = self.play.disabled = False
            self.set_step(self.step)

    def advance(self) -> None:
        """One step forward along the timeline, wrapping round at the end (what play does)."""
        self.step_slider.value = (self.step + 1) % (self.scene.steps + 1)

    def play_loop(self, stop: threading.Event) -> None:
        """Plays the timeline while ``play`` is ticked, until ``stop`` is set; run it on the main thread."""
        dt = float(np.median(np.diff(self.scene.t)))
        while not stop.is_set():
            if self.play.value and not self.live:
                self.advance()
            stop.wait(dt / float(self.speed.value))


def _drop_aborted_handshakes(record: logging.LogRecord) -> bool:
    # browsers open speculative connections and close them unused: websockets logs each with a traceback
    return not record.getMessage().startswith("opening handshake failed")


def check_port(host: str, port: int) -> None:
    """Refuse, before any work, an address the viewer cannot listen on exactly.

    viser takes every bind error for a taken port and moves on to the next port, for ever when the address
    is not this machine's: so the port is probed here first, with the same options the server binds with.

    Raises:
        BadInput: (``--host``) the name does not resolve, or is not an address of this machine; (``port``) the
            port is out of range or in use.
    """
    if not 0 < port <= 65535:
        raise BadInput("port", f"must be 1-65535, got {port}")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror as exc:
        raise BadInput("--host", f"cannot resolve {host!r}: {exc.strerror}") from None
    if not infos:
        raise BadInput("--host", f"cannot listen on {host}:{port}: no address")
    # asyncio's server (viser's) binds every address the name resolves to, and one failure sends viser on
    for family, kind, proto, _, address in infos:
        with socket.socket(family, kind, proto) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server binds: TIME_WAIT is no obstacle
            if family == socket.AF_INET6:
                probe.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 1)
            try:
                probe.bind(address)
            except OSError as exc:
                if exc.errno == errno.EADDRINUSE:
                    raise BadInput("port", f"{port} is in use on {host}; give another with --port") from None
                raise BadInput("--host", f"cannot listen on {host}:{port}: {exc.strerror}") from None


def start_server(*, host: str = "127.0.0.1", port: int = 8080) -> viser.ViserServer:
    """A viser server on exactly ``host:port``.

    Raises:
        BadInput: (``port``) the port is out of range or in use.
    """
    logger = logging.getLogger("websockets.server")
    if _drop_aborted_handshakes not in logger.filters:
        logger.addFilter(_drop_aborted_handshakes)
    check_port(host, port)
    server = viser.ViserServer(host=host, port=port, verbose=False)
    if server.get_port() != port:  # taken between the probe and the server
        server.stop()
        raise BadInput("port", f"{port} is in use on {host}; give another with --port")
    return server


class CtrlC:
    """While it is entered (on the main thread), Ctrl-C sets ``stop`` instead of raising KeyboardInterrupt
    wherever the main thread happens to be: raised inside viser's calls, it sometimes left the process unable
    to exit (the CI suite hung on Ctrl-C in 3 of 6 full runs)."""

    def __init__(self, stop: threading.Event) -> None:
        self.stop, self._previous = stop, None

    def __enter__(self) -> "CtrlC":
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, lambda signum, frame: self.stop.set())
        return self

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


def serve(scene: ViewerScene, *, host: str = "127.0.0.1", port: int = 8080,
          stop: threading.Event | None = None, on_ready=None) -> None:
    """Serve a scene until Ctrl-C (or ``stop``), printing the URL; returns when stopped.

    Args:
        scene: what to show.
        host: the address to bind; 127.0.0.1 keeps it on this machine.
        port: the port.
        stop: set it to stop the server from another thread.
        on_ready: called with the :class:`SceneViewer` once the page is served.

    Raises:
        BadInput: the port is in use.
    """
    server = start_server(host=host, port=port)
    stop = stop or threading.Event()
    try:
        with CtrlC(stop):
            viewer = SceneViewer(server, scene)
            print(f"pushtrack view: serving {scene.trial.path} at http://{host}:{server.get_port()} (Ctrl-C stops)",
                  flush=True)
            if on_ready is not None:
                on_ready(viewer)
            viewer.play_loop(stop)
    finally:
        server.stop()
