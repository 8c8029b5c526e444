"""The browser viewer: a :class:`~pushtrack.viewer.scene.ViewerScene` drawn with viser, with a timeline.

viser's callbacks run on its thread pool; they only read the scene's numpy arrays and move viser handles
(no pybullet anywhere in the viewer: the arm is placed by the numpy kinematics of sim.katana).
Quaternions are x, y, z, w everywhere else in pushtrack; :func:`viser_pose` is the one place they
become viser's w, x, y, z.
"""

from __future__ import annotations

import logging
import signal
import threading
from dataclasses import dataclass

import numpy as np
import viser
import viser.uplot

from predictors.se3 import pq_from_transform
from pushtrack.viewer.scene import PARTICLE_COLOR, PREDICTION_COLOR, ViewerScene

SPEEDS = ("0.25", "0.5", "1", "2", "4")  # multiples of real time
SAMPLE_GHOSTS = 20  # at most this many sampled objects drawn at the current step
ESTIMATE_OPACITY = 0.75
SAMPLE_COLOR = tuple(int(0.45 * c + 0.55 * 255) for c in PREDICTION_COLOR)  # a faint prediction green
# the browser's first view: VIEW_DISTANCE metres from the object's start, VIEW_ELEVATION above the table,
# turned VIEW_AZIMUTH_OFFSET from the recording camera about the vertical
VIEW_DISTANCE, VIEW_ELEVATION, VIEW_AZIMUTH_OFFSET, VIEW_FOV = 1.0, np.radians(40.0), np.radians(45.0), np.radians(50.0)


def viser_pose(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A pose as viser wants it: the one conversion from our x, y, z, w quaternions to viser's w, x, y, z.

    Args:
        T: array, shape (..., 4, 4).

    Returns:
        wxyz: array, shape (..., 4). position: array, shape (..., 3).
    """
    p, q_xyzw = pq_from_transform(T)
    return np.concatenate([q_xyzw[..., 3:], q_xyzw[..., :3]], axis=-1), p


def _place(handle, T: np.ndarray) -> None:
    handle.wxyz, handle.position = viser_pose(T)


def _slug(name: str) -> str:
    return name.replace(" ", "_")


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

    Attributes:
        step_slider, play, speed: the timeline's controls.
        objects: trajectory name → the handle of its object mesh.
        toggles: layer name → its checkbox.
    """

    def __init__(self, server: viser.ViserServer, scene: ViewerScene) -> None:
        self.server, self.scene = server, scene
        self.step = 0
        self._lock = threading.Lock()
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
            centres = tr.T_world_object[:, :3, 3].astype(np.float32)
            self.paths[tr.name] = self.server.scene.add_line_segments(
                f"/paths/{_slug(tr.name)}", np.stack([centres[:-1], centres[1:]], axis=1), tr.color,
                thickness=2.0, thickness_units="screen")

    def _add_samples(self) -> None:
        self.sample_paths = self.sample_ghosts = None
        samples = self.scene.samples
        if samples is None:
            return
        centres = samples[:, :, :3, 3].astype(np.float32)  # (K, T+1, 3)
        segments = np.stack([centres[:, :-1], centres[:, 1:]], axis=2).reshape(-1, 2, 3)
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
        if self.scene.particles is not None:
            self.particles = self.server.scene.add_point_cloud(
                "/particles", self.scene.particles[0], PARTICLE_COLOR, point_size=0.003, precision="float32")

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
            self.step_slider = gui.add_slider("step", min=0, max=s.steps, step=1, initial_value=0)
            self.play = gui.add_checkbox("play", initial_value=False)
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
        self._add_error_plot()

    def _toggle(self, name: str, handles: list) -> None:
        box = self.server.gui.add_checkbox(name, initial_value=True)

        def update(_) -> None:
            for handle in handles:
                handle.visible = box.value

        box.on_update(update)
        self.toggles[name] = box

    def _add_error_plot(self) -> None:
        s = self.scene
        curves = [(tr.name, tr.error, tr.color) for tr in s.trajectories if tr.error is not None]
        if s.sample_error is not None:
            curves.append(("samples (mean)", s.sample_error.mean(axis=0), SAMPLE_COLOR))
        self.error_plot = None
        if not curves:
            return
        with self.server.gui.add_folder("E_t [mm]"):
            self.error_plot = self.server.gui.add_uplot(
                data=(s.t, *(1000.0 * e for _, e, _ in curves)),
                series=(viser.uplot.Series(label="t [s]"),
                        *(viser.uplot.Series(label=name, stroke="#%02x%02x%02x" % color, width=2)
                          for name, _, color in curves)),
                scales={"x": {"time": False}}, title="E_t (eq. 21) against the ground truth", aspect=1.6)

    # --- the timeline -------------------------------------------------------------------------------------------
    def set_step(self, k: int) -> None:
        """Show step ``k``: moves the arm, the objects, the ghosts, the particles and the video frame."""
        s = self.scene
        k = int(np.clip(k, 0, s.steps))
        with self._lock, self.server.atomic():
            self.step = k
            for name, T in self._link_poses(k).items():
                _place(self.links[name], T)
            for tr in s.trajectories:
                _place(self.objects[tr.name], tr.T_world_object[k])
            if self.sample_ghosts is not None:
                wxyz, p = viser_pose(s.samples[self._ghost_index, k])
                self.sample_ghosts.batched_wxyzs, self.sample_ghosts.batched_positions = wxyz, p
            if self.particles is not None:
                self.particles.points = s.particles[k]
            if self.frustum is not None and s.frames is not None:
                self.frustum.image = s.frames[k]
            errors = "".join(f" · {tr.name} E_t = {1000 * tr.error[k]:.1f} mm" for tr in s.trajectories
                             if tr.error is not None)
            self.status.content = f"t = {s.t[k]:.2f} s (step {k} of {s.steps}){errors}"

    def advance(self) -> None:
        """One step forward along the timeline, wrapping round at the end (what play does)."""
        self.step_slider.value = (self.step + 1) % (self.scene.steps + 1)

    def play_loop(self, stop: threading.Event) -> None:
        """Plays the timeline while ``play`` is ticked, until ``stop`` is set; run it on the main thread."""
        dt = float(np.median(np.diff(self.scene.t)))
        while not stop.is_set():
            if self.play.value:
                self.advance()
            stop.wait(dt / float(self.speed.value))


def _drop_aborted_handshakes(record: logging.LogRecord) -> bool:
    # browsers open speculative connections and close them unused: websockets logs each with a traceback
    return not record.getMessage().startswith("opening handshake failed")


def serve(scene: ViewerScene, *, host: str = "127.0.0.1", port: int = 8080,
          stop: threading.Event | None = None, on_ready=None) -> None:
    """Serve a scene until Ctrl-C (or ``stop``), printing the URL; returns when stopped.

    Args:
        scene: what to show.
        host: the address to bind; 127.0.0.1 keeps it on this machine.
        port: the port.
        stop: set it to stop the server from another thread.
        on_ready: called with the :class:`SceneViewer` once the page is served.
    """
    logger = logging.getLogger("websockets.server")
    if _drop_aborted_handshakes not in logger.filters:
        logger.addFilter(_drop_aborted_handshakes)
    server = viser.ViserServer(host=host, port=port, verbose=False)
    stop = stop or threading.Event()
    previous = None
    if threading.current_thread() is threading.main_thread():
        # Ctrl-C sets `stop` rather than raising KeyboardInterrupt wherever the main thread happens to be:
        # raised inside viser's calls, it sometimes left the process unable to exit (the CI suite hung on
        # Ctrl-C in 3 of 6 full runs)
        previous = signal.signal(signal.SIGINT, lambda signum, frame: stop.set())
    try:
        viewer = SceneViewer(server, scene)
        if port and server.get_port() != port:
            print(f"pushtrack view: port {port} is taken; using {server.get_port()}", flush=True)
        print(f"pushtrack view: serving {scene.trial.path} at http://{host}:{server.get_port()} (Ctrl-C stops)",
              flush=True)
        if on_ready is not None:
            on_ready(viewer)
        viewer.play_loop(stop)
    finally:
        server.stop()
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
