"""Frames (mas_quant_env.render) and videos (mas_quant_env.video): correct arrays, one figure
per env drawn incrementally (no fresh figure per frame), frame rate in simulated time, episodes
to files, written whole or not at all.

No timing is asserted; the incremental drawing is checked against a full redraw instead.
"""

import shutil
import sys

import gymnasium
import numpy as np
import pytest

pytest.importorskip("matplotlib")

import mas_quant_env  # noqa: F401  (registers the Gymnasium id)
from mas_quant_env import consensus_tracking_v0, render, video
from mas_quant_env.files import temp_files
from mas_quant_env.render import EpisodeView, Renderer
from mas_quant_env.topology import Graph

ACT = np.array([0.3], np.float32)


def _env(**kw):
    return consensus_tracking_v0.parallel_env(render_mode="rgb_array", **kw)


def _steps(e, k, value=ACT):
    for _ in range(k):
        e.step({a: value for a in e.agents})


def test_frames_are_rgb_arrays_that_follow_the_state():
    e = _env()
    e.reset(seed=0)
    f0 = e.render()
    assert f0.dtype == np.uint8 and f0.shape == (320, 720, 3) and f0.flags.c_contiguous
    assert np.array_equal(e.render(), f0)  # same state, same frame
    _steps(e, 50)
    f1 = e.render()
    assert f1.shape == f0.shape and (f1 != f0).any(axis=2).sum() > 200  # the lines grew
    f1[:] = 0  # a copy: the next frame is not affected
    assert e.render().std() > 0
    e.close()


def test_one_figure_drawn_incrementally():
    e = _env()
    e.reset(seed=0)
    e.render()
    r = e._view._renderer
    fig = r._fig
    for _ in range(300):
        _steps(e, 1)
        e.render()
    assert e._view._renderer is r and r._fig is fig
    # whole-figure draws only when an axis range grows: far fewer than the 301 frames
    assert 1 <= r.n_full_draws <= 12, r.n_full_draws


def test_incremental_frame_matches_a_full_redraw():
    e = _env()
    e.reset(seed=1)
    e.render()
    for k in range(400):
        _steps(e, 1, np.array([np.sin(0.05 * k)], np.float32))
        if k % 3 == 0:
            e.render()
    inc = e.render()
    v = e._view
    draws = v._renderer.n_full_draws
    n = v._n
    r = v._renderer
    full = r.draw(
        v._t[:n], v._y[:n], v._yr[:n], t_max=v._t_max(v._t[n - 1]), extends=False, ylim=r.ylim
    )  # same axis ranges, all lines redrawn at once
    assert r.n_full_draws == draws  # nothing but the lines was redrawn
    differ = (np.abs(inc.astype(int) - full.astype(int)).max(axis=2) > 60).mean()
    assert differ < 0.01, differ  # only antialiasing at the joints of the pieces


def test_new_episode_starts_the_lines_anew():
    e = _env()
    e.reset(seed=0)
    e.render()
    _steps(e, 120)
    e.render()
    e.reset(seed=0)
    _steps(e, 30)
    fresh = _env()
    fresh.reset(seed=0)
    _steps(fresh, 30)
    assert np.array_equal(e.render(), fresh.render())


def test_frame_before_reset_and_large_graphs():
    e = _env(graph=Graph.random(40, 0, mean_in_degree=2.0))
    f = e.render()  # the initial condition
    assert f.shape == (320, 720, 3) and f.std() > 0
    e.reset(seed=0)
    _steps(e, 5)
    assert len(e._view._renderer._lines) == render.MAX_LINES
    assert e.render().shape == f.shape


def test_diverging_state_stays_drawable():
    e = consensus_tracking_v0.parallel_env(render_mode="rgb_array", u_max=None)
    e.reset(seed=0)
    e.step({a: np.array([1e300]) for a in e.agents})
    f = e.render()
    assert f.dtype == np.uint8 and f.std() > 0


def test_every_and_fps_in_simulated_time():
    e = _env(dt=0.02)
    b = e._batch
    v = EpisodeView(b, "rgb_array", every=5)
    assert v.every == 5 and v.fps == pytest.approx(10.0)  # 1 / (5 * 0.02)
    legacy = EpisodeView(b, "human", 30)  # the views' call: fps -> every = round(1 / (fps dt))
    assert legacy.every == legacy.frame_every == 2 and legacy.fps == pytest.approx(25.0)
    assert EpisodeView(b, "rgb_array").every == 1 and EpisodeView(b, "rgb_array").fps == 50.0
    assert EpisodeView(b, "human").every == 2  # about 30 frames per simulated second
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="render_every"):
            EpisodeView(b, "rgb_array", every=bad)
    assert render.default_every(0.01) == 3 and render.default_every(0.01, 25.0) == 4
    assert render.default_every(0.5) == 1


def test_human_mode_draws_every_k_steps_without_a_display():
    e = consensus_tracking_v0.parallel_env(render_mode="human")
    e._view = EpisodeView(e._batch, "human", every=4)
    e.reset(seed=0)
    due = []
    for _ in range(12):
        e.step({a: ACT for a in e.agents})
        due.append(e._view._renderer is not None)
    assert due.index(True) == 3  # the first frame after step 4
    assert e.render() is None
    e.close()


def test_time_axis_covers_the_episode():
    e = _env(max_cycles=500)
    e.reset(seed=0)
    v = e._view
    assert v._t_max(0.0) == pytest.approx(5.0)  # the episode, 500 steps of 0.01 s
    long = _env(max_cycles=10**9)
    long.reset(seed=0)
    lv = long._view
    assert lv._t_max(1.0) == pytest.approx(30.0)  # the scenario's horizon...
    assert lv._t_max(31.0) == pytest.approx(60.0)  # ...doubled as needed
    assert lv._t_max(200.0) == pytest.approx(240.0)


def test_renderer_rejects_bad_arguments():
    g = Graph.paper()
    with pytest.raises(ValueError, match="mode"):
        Renderer(g, "ansi")
    with pytest.raises(ValueError, match="fps"):
        Renderer(g, "rgb_array", fps=0.0)
    r = Renderer(g, "rgb_array")
    with pytest.raises(ValueError, match="rows"):
        r.draw(np.zeros(3), np.zeros((2, 4)), np.zeros(3))


def test_rgb_of_rgba():
    a = np.random.default_rng(0).integers(0, 256, (5, 7, 4), dtype=np.uint8)
    out = render._rgb(a)
    assert out.shape == (5, 7, 3) and out.dtype == np.uint8 and np.array_equal(out, a[..., :3])


# ---------------------------------------------------------------------- whole episodes
def _gif_frames(path):
    from PIL import Image

    with Image.open(path) as im:
        return im.n_frames, im.info["duration"], im.size


def test_record_parallel_episode_to_gif(tmp_path):
    e = _env(max_cycles=42)
    out = tmp_path / "ep.gif"
    seen = []

    def policy(obs):
        seen.append(len(obs))
        return np.full((len(obs), 1), 0.2)

    info = video.record_episode(e, policy, out, every=4, seed=3)
    # the reset frame, steps 4, 8, ..., 40, and the last (42)
    assert info["frames"] == 12 and info["steps"] == 42 and seen == [4] * 42
    assert info["fps"] == pytest.approx(25.0) and info["sim_seconds"] == pytest.approx(0.42)
    assert len(info["return"]) == 4 and all(r < 0 for r in info["return"])
    n, duration, size = _gif_frames(out)
    assert n == 12 and duration == 40 and size == (720, 320)


def test_record_gymnasium_episode_with_dict_free_policy(tmp_path):
    g = gymnasium.make("mas_quant_env/ConsensusTracking-v0", render_mode="rgb_array", max_cycles=10)
    info = video.record_episode(
        g, lambda obs: np.zeros(4, np.float32), tmp_path / "g.gif", every=3, fps=5.0, max_steps=7
    )
    assert info["steps"] == 7 and info["frames"] == 1 + 2 + 1 and info["fps"] == 5.0
    assert isinstance(info["return"], float)
    assert _gif_frames(tmp_path / "g.gif")[:2] == (4, 200)
    g.close()


def test_record_default_every_is_25_fps(tmp_path):
    e = _env(max_cycles=8)
    info = video.record_episode(e, lambda obs: {a: ACT for a in obs}, tmp_path / "d.gif")
    assert info["every"] == 4 and info["fps"] == pytest.approx(25.0) and info["frames"] == 3


def _have_ffmpeg():
    try:
        video.ffmpeg_path()
    except RuntimeError:
        return False
    return True


@pytest.mark.skipif(not _have_ffmpeg(), reason="no ffmpeg (pip install imageio-ffmpeg)")
def test_record_episode_to_mp4(tmp_path):
    e = _env(max_cycles=60)
    out = tmp_path / "ep.mp4"
    info = video.record_episode(e, lambda obs: np.zeros((4, 1)), out, every=2, seed=0)
    assert info["frames"] == 31 and info["fps"] == pytest.approx(50.0)
    data = out.read_bytes()
    assert data[4:8] == b"ftyp" and len(data) > 1000
    try:
        import imageio_ffmpeg
    except ImportError:
        return
    frames, secs = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert frames == 31 and secs == pytest.approx(31 / 50.0, abs=0.05)


def test_mp4_without_ffmpeg_names_what_to_install(tmp_path, monkeypatch):
    from matplotlib import animation

    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    monkeypatch.setattr(animation.writers, "is_available", lambda name: False)
    monkeypatch.setattr(shutil, "which", lambda name: None)
    e = _env(max_cycles=5)
    with pytest.raises(RuntimeError, match=r"pip install \"mas_quant_env\[video\]\".*imageio-ffmpeg.*\.gif"):
        video.record_episode(e, lambda obs: np.zeros((4, 1)), tmp_path / "x.mp4")
    assert not e.agents  # refused before the episode started
    assert not (tmp_path / "x.mp4").exists()


def test_record_episode_rejects_bad_arguments(tmp_path):
    pol = lambda obs: np.zeros((4, 1))  # noqa: E731
    with pytest.raises(ValueError, match="render_mode='rgb_array'"):
        video.record_episode(consensus_tracking_v0.parallel_env(), pol, tmp_path / "a.gif")
    with pytest.raises(ValueError, match=r"\.mp4.*\.gif.*'.*a\.avi'"):
        video.record_episode(_env(), pol, tmp_path / "a.avi")
    with pytest.raises(ValueError, match="every must be an integer >= 1"):
        video.record_episode(_env(), pol, tmp_path / "a.gif", every=0)
    with pytest.raises(ValueError, match="max_steps"):
        video.record_episode(_env(), pol, tmp_path / "a.gif", max_steps=0)
    with pytest.raises(ValueError, match="fps"):
        video.record_episode(_env(), pol, tmp_path / "a.gif", fps=-1.0)
    with pytest.raises(TypeError, match="mas_quant_env ParallelEnv or Gymnasium env"):
        video.record_episode(gymnasium.make("CartPole-v1", render_mode="rgb_array"), pol, tmp_path / "a.gif")


def test_copies_of_a_rendering_env_render_on_their_own():
    import copy
    import pickle

    e = _env()
    e.reset(seed=0)
    _steps(e, 20)
    e.render()
    for clone in (copy.deepcopy(e), pickle.loads(pickle.dumps(e))):
        assert clone._view._renderer is None  # figures are not copied, rebuilt on demand
        _steps(clone, 5)
        f = clone.render()
        assert f.shape == (320, 720, 3) and clone._view._n == 26
    assert e._view._n == 21 and e.render().shape == (320, 720, 3)


def test_video_names_stay_importable_from_render():
    for name in ("record_episode", "video_writer", "ffmpeg_path", "VIDEO_SUFFIXES", "FFMPEG_SUFFIXES"):
        assert getattr(render, name) is getattr(video, name)
    with pytest.raises(AttributeError, match="no_such_name"):
        render.no_such_name  # noqa: B018


def test_frame_data_is_what_the_view_draws():
    e = _env()
    e.reset(seed=0)
    _steps(e, 3)
    d = e._batch.frame_data()
    m = e.measurements()
    assert d.t == pytest.approx(0.03) and d.decision == 3 and np.array_equal(d.y, m["y"])
    assert d.y_r == e._batch.ref[0, 0] and e._view._t[e._view._n - 1] == d.t
    with pytest.raises(AttributeError):
        d.t = 1.0  # frozen
    d0 = e._batch.initial_frame_data()
    assert d0.t == 0.0 and d0.decision == 0 and np.array_equal(d0.y, e.scenario.y0)
    assert e.decision_period == e._batch.decision_period == pytest.approx(0.01)


class _PolicyError(Exception):
    pass


def _failing_policy(after):
    calls = []

    def policy(obs):
        calls.append(1)
        if len(calls) > after:
            raise _PolicyError("the policy failed")
        return np.zeros((len(obs), 1))

    return policy


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_a_failing_recording_leaves_no_video_and_no_temporary_file(tmp_path, suffix):
    if suffix == ".mp4" and not _have_ffmpeg():
        pytest.skip("no ffmpeg (pip install imageio-ffmpeg)")
    out = tmp_path / f"ep{suffix}"
    with pytest.raises(_PolicyError):
        video.record_episode(_env(max_cycles=40), _failing_policy(12), out, every=2, seed=0)
    assert not out.exists() and temp_files(out) == [] and list(tmp_path.iterdir()) == []
    out.write_bytes(b"an earlier video")  # an existing target is left as it was
    with pytest.raises(_PolicyError):
        video.record_episode(_env(max_cycles=40), _failing_policy(12), out, every=2, seed=0)
    assert out.read_bytes() == b"an earlier video" and temp_files(out) == []


def test_writers_write_a_temporary_file_renamed_at_close(tmp_path):
    out = tmp_path / "w.gif"
    w = video.video_writer(out, 10.0)
    frame = np.zeros((8, 8, 3), np.uint8)
    frame[:4] = 200
    w.write(frame)
    w.write(frame[::-1])
    assert not out.exists()  # nothing at the target before close
    w.close()
    assert out.exists() and temp_files(out) == [] and _gif_frames(out)[0] == 2
    with pytest.raises(ValueError, match="bad frame"):
        with video.video_writer(tmp_path / "x.gif", 10.0) as w:
            w.write(frame)
            raise ValueError("bad frame")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.gif"]
    video.video_writer(tmp_path / "none.gif", 10.0).close()  # no frames: no file, no error
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.gif"]


@pytest.mark.skipif(not _have_ffmpeg(), reason="no ffmpeg (pip install imageio-ffmpeg)")
def test_ffmpeg_failure_leaves_no_video(tmp_path):
    out = tmp_path / "odd.mp4"
    with video.video_writer(out, 10.0) as w:
        w.write(np.zeros((8, 8, 3), np.uint8))
        with pytest.raises(ValueError, match="frame size changed"):
            w.write(np.zeros((16, 8, 3), np.uint8))
        w.discard()
    assert list(tmp_path.iterdir()) == []
