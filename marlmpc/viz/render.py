"""MuJoCo offscreen rendering of one recorded episode to an mp4 (imageio-ffmpeg) and a
still PNG (the paper's Figure 1).

Rendering uses crazyflow's MuJoCo scene, with a box-and-disc rover added for the landing
task. MuJoCo picks its GL backend from ``MUJOCO_GL``: ``egl`` (default here; Mesa's
software EGL works without a GPU or display) or ``osmesa`` (needs libOSMesa). The variable
must be set before MuJoCo is imported; :func:`ensure_gl` sets ``egl`` if it is unset.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax.numpy as jnp
import numpy as np

RENDER_ROVER_SIZE = (0.12, 0.10, 0.05)
"""Half sizes (m) of the rover box drawn for the landing task."""


def ensure_gl() -> str:
    """Set ``MUJOCO_GL=egl`` unless the user chose a backend; returns the backend."""
    return os.environ.setdefault("MUJOCO_GL", "egl")


def gl_available() -> bool:
    """Whether MuJoCo can open an offscreen GL context with the chosen backend."""
    ensure_gl()
    try:
        import mujoco

        ctx = mujoco.GLContext(8, 8)
        ctx.make_current()
        ctx.free()
    except Exception:  # no EGL/OSMesa library or no usable device
        return False
    return True


def lift_rovers(poses: np.ndarray, bodies: tuple[str, ...]) -> np.ndarray:
    """Poses (..., K, 7) with each rover body's centre raised from the floor to its drawn
    box's half height (``RENDER_ROVER_SIZE``); ``bodies`` are the K kinds."""
    out = np.array(poses, copy=True)
    for k, kind in enumerate(bodies):
        if kind == "rover":
            out[..., k, 2] += RENDER_ROVER_SIZE[2]
    return out


class EpisodeRenderer:
    """Offscreen renderer of crazyflow's scene with ``n_drones`` drones (+ a rover)."""

    def __init__(
        self,
        n_drones: int,
        rover: bool,
        width: int = 640,
        height: int = 360,
        camera: dict | None = None,
        pad_radius: float = 0.15,
        pad_height: float = 0.15,
    ):
        ensure_gl()
        import mujoco
        from crazyflow.sim import Sim

        self.sim = Sim(n_worlds=1, n_drones=n_drones)
        self.rover_mocap = None
        if rover:
            body = self.sim.spec.worldbody.add_body(name="render_rover", mocap=True)
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=list(RENDER_ROVER_SIZE),
                rgba=[0.2, 0.2, 0.25, 1.0],
                contype=0,
                conaffinity=0,
            )
            top = pad_height - RENDER_ROVER_SIZE[2]
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=[pad_radius, 0.005, 0],
                pos=[0, 0, top],
                rgba=[0.9, 0.6, 0.1, 1.0],
                contype=0,
                conaffinity=0,
            )
            self.sim.build_mjx()
            self.rover_mocap = int(self.sim.mj_model.body("render_rover").mocapid[0])
        self.drone_ids = np.asarray(self.sim.data.core.drone_mocap_ids)
        self.width, self.height = width, height
        self.camera = camera or {"distance": 6.0, "elevation": -25.0, "azimuth": 135.0}

    def frame(self, poses: np.ndarray) -> np.ndarray:
        """(height, width, 3) uint8 image of one step's poses (K, 7), drones first."""
        pos = np.asarray(self.sim.mjx_data.mocap_pos).copy()
        quat = np.asarray(self.sim.mjx_data.mocap_quat).copy()
        n = len(self.drone_ids)
        pos[0, self.drone_ids] = poses[:n, :3]
        quat[0, self.drone_ids] = np.roll(poses[:n, 3:], 1, axis=-1)  # MuJoCo: w first
        if self.rover_mocap is not None:
            pos[0, self.rover_mocap] = poses[n, :3]
            quat[0, self.rover_mocap] = np.roll(poses[n, 3:], 1)
        self.sim.mjx_data = self.sim.mjx_data.replace(
            mocap_pos=jnp.asarray(pos), mocap_quat=jnp.asarray(quat)
        )
        return self.sim.render(
            mode="rgb_array", width=self.width, height=self.height, cam_config=self.camera
        )


def camera_for(poses: np.ndarray) -> dict:
    """A fixed free camera that frames every position of ``poses`` (T, K, 7)."""
    pts = poses[..., :3].reshape(-1, 3)
    centre = (pts.min(0) + pts.max(0)) / 2
    extent = float(np.max(pts.max(0) - pts.min(0)))
    return {
        "distance": max(1.2, 1.6 * extent),
        "elevation": -25.0,
        "azimuth": 135.0,
        "lookat": np.asarray(centre, np.float64),
    }


def write_video(frames: list[np.ndarray], path: Path, fps: int) -> Path:
    """Encode ``frames`` to an mp4 with imageio-ffmpeg."""
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=1) as writer:
        for f in frames:
            writer.append_data(f)
    return path


def render_episode(
    poses: np.ndarray,
    n_drones: int,
    out: Path,
    rover: bool = False,
    every: int = 2,
    control_freq: int = 50,
    width: int = 640,
    height: int = 360,
    still: Path | None = None,
) -> int:
    """Render poses (T, K, 7) of one episode, every ``every``-th step, to the mp4 ``out`` at
    real time, plus the last frame as the PNG ``still`` (default: ``out`` with .png).

    Returns:
        the number of video frames written.
    """
    if poses.ndim != 3 or poses.shape[-1] != 7 or len(poses) == 0:
        raise ValueError(f"poses must be (T > 0, K, 7), got {poses.shape}")
    import imageio.v2 as imageio

    renderer = EpisodeRenderer(n_drones, rover, width, height, camera_for(poses))
    steps = list(range(0, len(poses), every))
    if steps[-1] != len(poses) - 1:
        steps.append(len(poses) - 1)
    frames = [renderer.frame(poses[t]) for t in steps]
    write_video(frames, out, fps=max(1, round(control_freq / every)))
    still = Path(out).with_suffix(".png") if still is None else Path(still)
    imageio.imwrite(still, frames[-1])
    return len(frames)
