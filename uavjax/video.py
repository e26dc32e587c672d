"""Videos of evaluation trials: MuJoCo's offscreen renderer (`mujoco.Renderer`).

`record(flight, policy, init_carry, params, key, count)` flies an evaluation's trials with
its own compiled programs (uavjax.evaluation.Flight) and keeps every control step's vehicle
pose, target and lidar ranges of the first `count`; `frames` and `write_video` render them:
the arena (walls drawn see-through), the obstacles, the vehicle, the target (a green sphere
of the arrival radius), the 20 lidar rays (red where an obstacle is nearer than 1 m) and the
path flown so far, one frame per control step, trial after trial, to an MP4 (imageio-ffmpeg,
the `video` extra) or a GIF (Pillow). `python eval.py --run-dir RUN --video` (and
`--approach bug2 --video`) films the first trials of the evaluation set.

Headless machines need an offscreen OpenGL, chosen by `MUJOCO_GL` before MuJoCo is imported:
`import uavjax` sets `MUJOCO_GL` to `egl` or `osmesa` (whichever library is installed) on
Linux when neither a display nor MUJOCO_GL is set.
"""

from __future__ import annotations

import copy
import warnings
from pathlib import Path
from typing import Any, Callable

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from uavjax.envs import lidar, worlds
from uavjax.envs import scene as scene_xml
from uavjax.errors import UsageError

WALLS = ("wall_px", "wall_nx", "wall_py", "wall_ny", "ceiling")
NEAR = 1.0  # m: rays shorter than this are drawn red


class RenderError(UsageError):
    """No offscreen OpenGL context (one line, with what to set)."""


@struct.dataclass
class Recording:
    """Per control step t = 0..T and trial: (T + 1, trials, ...), numpy after `record`."""

    qpos: Any
    target: Any
    ranges: Any
    live: Any
    """True up to and including the step that ended the trial."""
    layout: Any = None
    """In a random world: each trial's obstacles (uavjax.envs.worlds.Layout, batched)."""


def record(flight, policy: Callable, init_carry: Callable, params: Any, key: jax.Array,
           count: int, values: dict | None = None) -> Recording:
    """Fly `flight`'s episodes of `key` (a uavjax.evaluation.Flight: the evaluation's own
    programs, so the trials are the evaluation's as it flew them) with a rollout policy of
    uavjax.evaluation (`policy(params, state, carry)`), keeping what the video draws of the
    first `count`."""
    if not 1 <= count <= flight.num_episodes:
        raise ValueError(f"count must be in 1..{flight.num_episodes}, got {count}")
    beams = flight.env.config.num_beams
    steps, layout, ended = [], None, np.zeros(count, bool)

    def observe(state, done):
        nonlocal layout, ended
        if not steps and "layout" in state.info:  # a random world's obstacles, per trial
            layout = jax.tree.map(lambda x: np.asarray(x)[:count], state.info["layout"])
        steps.append(Recording(np.asarray(state.pipeline_state.qpos)[:count],
                               np.asarray(state.info["target"])[:count],
                               np.asarray(state.obs)[:count, :beams], ~ended))
        ended = np.asarray(done)[:count]

    flight.fly(policy, init_carry, params, key, values, observe)
    return jax.tree.map(lambda *x: np.stack(x), *steps).replace(layout=layout)


def _renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    try:
        return mujoco.Renderer(model, height, width)
    except Exception as err:  # no GL context: the messages differ by backend
        raise RenderError(f"cannot open an offscreen OpenGL context ({type(err).__name__}: "
                          f"{str(err).strip().splitlines()[0] if str(err).strip() else ''}); "
                          "on a headless machine set MUJOCO_GL=egl or MUJOCO_GL=osmesa") from None


def check_renderer(env) -> None:
    """RenderError (one line) unless an offscreen OpenGL context opens for `env`'s model:
    what a video needs, checked before the trials are flown."""
    _renderer(env.mj_model, 16, 16).close()


def _add(scene: mujoco.MjvScene) -> mujoco.MjvGeom | None:
    if scene.ngeom >= scene.maxgeom:
        return None
    scene.ngeom += 1
    return scene.geoms[scene.ngeom - 1]


def _sphere(scene, pos, radius, rgba) -> None:
    g = _add(scene)
    if g is not None:
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius, 0, 0]),
                            np.asarray(pos, np.float64), np.eye(3).ravel(),
                            np.asarray(rgba, np.float32))


def _line(scene, start, end, width, rgba) -> None:
    g = _add(scene)
    if g is not None:
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3),
                            np.eye(3).ravel(), np.asarray(rgba, np.float32))
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, width,
                             np.asarray(start, np.float64), np.asarray(end, np.float64))


def frames(env, rec: Recording, height: int = 360, width: int = 480,
           hold: int = 5):
    """RGB frames (height, width, 3) uint8, trial after trial: every live step, then `hold`
    copies of a trial's last frame."""
    model = copy.copy(env.mj_model)  # a random world's obstacles are set in it per trial
    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, scene_xml.LIDAR_SITE)
    walls = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in WALLS}
    directions = lidar.beam_directions(env.config.num_beams, env.config.lidar_fov_deg)
    radius = env.config.arrival_radius
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = (0.0, 0.0, 1.5)
    camera.distance, camera.elevation, camera.azimuth = 14.0, -58.0, 90.0
    renderer = _renderer(model, height, width)
    try:
        for trial in range(rec.qpos.shape[1]):
            if rec.layout is not None:
                _set_layout(model, env.mj_model, jax.tree.map(lambda x: x[trial], rec.layout))
            steps = int(rec.live[:, trial].sum())
            path = []
            for t in range(steps):
                data.qpos[:] = rec.qpos[t, trial]
                mujoco.mj_forward(model, data)
                renderer.update_scene(data, camera)
                scene = renderer.scene
                for g in scene.geoms[:scene.ngeom]:
                    if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.objid in walls:
                        g.rgba[3] = min(g.rgba[3], 0.15)
                _sphere(scene, rec.target[t, trial], radius, (0.1, 0.85, 0.2, 0.45))
                origin = data.site_xpos[site].copy()
                rays = directions @ data.site_xmat[site].reshape(3, 3).T
                for r, d in zip(rec.ranges[t, trial], rays):
                    colour = (1.0, 0.15, 0.1, 0.9) if r < NEAR else (1.0, 0.8, 0.1, 0.5)
                    _line(scene, origin, origin + r * d, 1.5, colour)
                path.append(origin)
                for a, b in zip(path[:-1], path[1:]):
                    _line(scene, a, b, 2.5, (0.2, 0.6, 1.0, 1.0))
                pixels = renderer.render()
                yield pixels
            for _ in range(hold if steps else 0):
                yield pixels
    finally:
        renderer.close()


def _set_layout(model: mujoco.MjModel, base: mujoco.MjModel, layout) -> None:
    """One trial's obstacles into the rendering model (positions, sizes, bounding radii)."""
    ids = worlds.slot_ids(base)
    pos, size = (np.asarray(x) for x in worlds.model_fields(
        layout, jnp.asarray(base.geom_pos), jnp.asarray(base.geom_size), ids))
    model.geom_pos[ids], model.geom_size[ids] = pos[ids], size[ids]
    model.geom_rbound[ids] = np.where(worlds.is_box(), np.linalg.norm(size[ids], axis=1),
                                      size[ids, 0] + size[ids, 1])


def write_video(path: str | Path, images, fps: float) -> Path:
    """Write the frames to `path`: .mp4 through imageio-ffmpeg (streamed), .gif through
    Pillow (kept in memory, palette frames)."""
    path = Path(path)
    tmp = path.with_name(path.stem + ".tmp" + path.suffix)
    if path.suffix == ".mp4":
        import imageio.v2 as imageio

        with warnings.catch_warnings():  # ffmpeg is a subprocess (fork + exec at once)
            warnings.filterwarnings("ignore", "os.fork", RuntimeWarning)
            with imageio.get_writer(tmp, fps=fps, codec="libx264", quality=7,
                                    macro_block_size=8) as writer:
                for image in images:
                    writer.append_data(image)
    elif path.suffix == ".gif":
        from PIL import Image

        pictures = [Image.fromarray(image).quantize(colors=128) for image in images]
        if not pictures:
            raise ValueError("no frames to write")
        pictures[0].save(tmp, save_all=True, append_images=pictures[1:],
                         duration=round(1000 / fps), loop=0)
    else:
        raise ValueError(f"video format must be .mp4 or .gif, got {path.name!r}")
    tmp.replace(path)
    return path


def mp4_available() -> bool:
    try:
        import imageio.v2  # noqa: F401
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return False
    return True
