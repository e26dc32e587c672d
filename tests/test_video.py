"""Videos (`eval.py --video`, uavjax.video): frames rendered headless by mujoco.Renderer,
the trials filmed are the evaluation's own, and the command's bad inputs."""

import csv

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from PIL import Image

import eval as eval_py
from uavjax import evaluation, video

SHORT = ["--approach", "bug2", "--scenario", "1", "--trials", "3", "--episode-length", "10"]
HOLD = 5  # video.frames' default


@pytest.mark.slow  # a policy's rollout and recording compiled; the fast tier films a hover
def test_a_runs_video_is_the_evaluations_trials(tmp_path):
    from test_eval import fake_run

    out = tmp_path / "out"
    run = fake_run(tmp_path / "run")
    assert eval_py.main(["--run-dir", str(run), *SHORT[2:], "--video", "--video-trials", "2",
                         "--video-format", "gif", "--out", str(out), "--no-figure"]) == 0
    stem = out / "3DDC-D-s1-nav-seed0"
    with open(f"{stem}.csv") as f:
        steps = [round(float(r["time_s"]) / 0.2) for r in csv.DictReader(f)]
    gif = Image.open(f"{stem}.gif")
    assert gif.size == (480, 360)
    # one frame per control step of the first two trials, their start included, then a hold
    # (at 10 frames/s; Pillow merges identical neighbours into one longer frame)
    durations = []
    for k in range(gif.n_frames):
        gif.seek(k)
        durations.append(gif.info["duration"])
    assert sum(durations) == 100 * (sum(s + 1 for s in steps[:2]) + 2 * HOLD)
    assert gif.n_frames >= sum(s + 1 for s in steps[:2])
    pictures = []
    for k in (0, gif.n_frames // 2, gif.n_frames - 1):
        gif.seek(k)
        pictures.append(np.asarray(gif.convert("RGB"), float))
    assert all(p.std() > 10 for p in pictures)  # a scene, not a blank
    changed = np.abs(pictures[0] - pictures[1]).sum(axis=-1) > 30
    assert changed.sum() > 200  # the drone, its rays and its path moved


def still(params, state, carry):
    """A rollout policy that hovers: the videos' own code, without compiling BUG2."""
    return jnp.zeros((state.obs.shape[0], 3)), carry


def no_carry(shape):
    return jnp.zeros(shape)


@pytest.mark.slow
def test_mp4_and_the_scene_drawn(tmp_path):
    from uavjax import eval_modes, protocol

    # the flight of the evaluation above (SHORT's setting): its programs, compiled once
    env = eval_modes.make_env({"task": "nav", "scenario": 1, "episode_length": 10})
    flight, _, _ = protocol.stepped(env, 3, None)
    rec = video.record(flight, still, no_carry, None, protocol.trial_key(0), 1)
    assert rec.qpos.shape == (11, 1, env.mj_model.nq) and rec.live.all()
    images = list(video.frames(env, rec, height=120, width=160, hold=0))
    assert len(images) == int(rec.live.sum()) and images[0].shape == (120, 160, 3)
    path = video.write_video(tmp_path / "v.mp4", images, fps=10)
    assert path.stat().st_size > 1000 and not (tmp_path / "v.tmp.mp4").exists()
    with pytest.raises(ValueError, match=".mp4 or .gif"):
        video.write_video(tmp_path / "v.avi", images, fps=10)


def test_no_gl_context_is_one_line(tmp_path, monkeypatch, capsys):
    def no_gl(*args, **kw):
        raise RuntimeError("eglInitialize failed\nmore lines")

    monkeypatch.setattr(mujoco, "Renderer", no_gl)
    with pytest.raises(SystemExit) as e:
        eval_py.main(SHORT + ["--video", "--video-trials", "1", "--out", str(tmp_path / "o"),
                              "--no-figure"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "MUJOCO_GL=egl" in err[0]


@pytest.mark.parametrize("argv,match", [
    (["--paper", "--video"], "--video films one evaluation"),
    (SHORT + ["--video", "--video-trials", "4"], "exceeds --trials"),
    (SHORT + ["--video", "--video-format", "webm"], "invalid choice"),
])
def test_video_bad_inputs(argv, match, capsys):
    with pytest.raises(SystemExit) as e:
        eval_py.main(argv)
    assert e.value.code == 2 and match in capsys.readouterr().err


@pytest.mark.slow
def test_a_random_worlds_obstacles_are_drawn_per_trial():
    import uavjax.envs as envs

    env = envs.make(scenario="random", wind=False, episode_length=2, num_pillars=(8, 8),
                    pillar_radius=(0.8, 0.8))
    rec = video.record(evaluation.Flight(env, 1), still, no_carry, None,
                       jax.random.PRNGKey(0), 1)
    assert int(rec.layout.active.sum()) >= 6  # (a slot may find no room)

    def pillar_pixels(rec):
        image = next(video.frames(env, rec, height=120, width=160, hold=0)).astype(int)
        r, g, b = image[..., 0], image[..., 1], image[..., 2]
        brown = (r > 90) & (r - b > 50) & (g < 0.85 * r)  # the pillars' material, lit
        return int(brown.sum())

    empty = rec.replace(layout=rec.layout.replace(active=np.zeros_like(rec.layout.active)))
    with_pillars, without = pillar_pixels(rec), pillar_pixels(empty)  # the same flight
    assert with_pillars > 2 * without and with_pillars - without > 500
