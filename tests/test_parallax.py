"""Sideways parallax (perception/parallax.py) and its use in the closing memory."""
import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from groundstation.perception.parallax import Parallax, parallax_distance
from groundstation.cli import _flight_config, build_parser
from groundstation.perception import ObstacleModel
from groundstation.types import Frame, Pose, WindowDistances

W, H, FOCAL = 256, 160, 128.0  # the FPV camera: 90° across 256 columns


def _scene(seed=0, size=(160, 1600)):
    rng = np.random.default_rng(seed)
    t = rng.integers(0, 256, (size[0] // 2, size[1] // 2), np.uint8)
    return cv2.resize(cv2.GaussianBlur(t, (0, 0), 1.0), size[::-1], interpolation=cv2.INTER_LINEAR)


def _view(scene, shift_px, noise=0.0, rng=None):
    """The part of a wide textured strip ``shift_px`` left of the start: what is ahead seen
    as it moves right in the picture by that much."""
    x0 = scene.shape[1] // 2 - W // 2
    M = np.float32([[1, 0, -x0 + shift_px], [0, 1, 0]])
    img = cv2.warpAffine(scene, M, (W, H), flags=cv2.INTER_LINEAR).astype(np.float32)
    if noise:
        img += rng.normal(0, noise, img.shape)
    return cv2.cvtColor(np.clip(img, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)


@pytest.mark.parametrize("px_per_frame", [1.0, 4.0, -6.0])
def test_the_sweep_is_how_fast_the_picture_moves_across(px_per_frame):
    scene, rng, fps = _scene(), np.random.default_rng(1), 15.0
    par = Parallax()
    sweeps = [par.update(k / fps, _view(scene, px_per_frame * k, 4.0, rng)) for k in range(10)]
    assert sweeps[0] is None  # one frame: nothing to compare
    want = px_per_frame / FOCAL * fps  # rad/s
    # Within 0.06 rad/s frame by frame, in noise: sliding at 0.3 m/s past a face 0.25 m off
    # (1.2 rad/s), 5 %.
    assert all(s == pytest.approx(want, abs=0.06) for s in sweeps[1:])
    assert np.median(sweeps[1:]) == pytest.approx(want, rel=0.05, abs=0.02)


def test_a_plain_wall_frames_too_far_apart_and_a_torn_frame_give_no_sweep():
    par = Parallax()
    plain = np.full((H, W, 3), 128, np.uint8)
    assert all(par.update(k / 15, plain) is None for k in range(4))
    scene, par = _scene(2), Parallax()
    par.update(0.0, _view(scene, 0.0))
    assert par.update(1.0, _view(scene, 3.0)) is None  # a second later: not one motion
    rng = np.random.default_rng(3)
    torn = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    assert par.update(1.07, torn) is None


def test_distance_is_the_sideways_speed_over_the_sweep_less_the_turn():
    # Sliding left at 0.3 m/s past a face 0.25 m ahead: it sweeps right at 1.2 rad/s; turning
    # left at 0.2 rad/s adds 0.2 rad/s to the sweep, which is taken out. Turning faster, the
    # turn is not known well enough to take out: no distance.
    assert parallax_distance(1.2, 0.3, 0.0) == pytest.approx(0.25)
    assert parallax_distance(1.4, 0.3, 0.2) == pytest.approx(0.25)
    assert parallax_distance(1.7, 0.3, 0.5) == math.inf
    assert parallax_distance(-1.2, -0.3, 0.0) == pytest.approx(0.25)  # sliding right
    assert parallax_distance(1.2, 0.05, 0.0) == math.inf  # hovering: no distance in it
    assert parallax_distance(-1.2, 0.3, 0.0) == math.inf  # the wrong way: it moves itself
    assert parallax_distance(None, 0.3, 0.0) == math.inf


def _slide(mem, sweep_of, centre=1.2, frames=12, v=0.3, fps=15.0, turn=0.0):
    """Slide left at ``v`` (body frame) from facing +x while turning at ``turn`` rad/s, 4
    control ticks a frame; each frame NSIDORA reads ``centre`` and the sweep is
    ``sweep_of(k)``. Returns the centre handed on each frame."""
    def at(t):  # the pose: its velocity is v along the body's left, whatever the heading
        a = turn * t
        x, y = (2.0 + v * (math.cos(a) - 1) / turn, v * math.sin(a) / turn) if turn else \
            (2.0, v * t)
        return Pose(t, x, y, 1.0, math.degrees(a), -v * math.sin(a), v * math.cos(a), 0)
    out = []
    for k in range(frames):
        t_frame = k / fps
        d = replace(WindowDistances(t_frame, 3.0, centre, 3.0, "test"), sweep=sweep_of(k))
        for j in range(4):
            r = mem(d, at(t_frame + j / (4 * fps)))
        out.append(r.centre)
    return out


def test_a_face_swept_across_while_sliding_is_brought_near():
    from groundstation.control.closing import ClosingMemory
    # A face 0.25 m ahead misread at 1.2 m: after two measured frames the arbiter is handed
    # the parallax distance.
    out = _slide(ClosingMemory(), lambda k: 0.3 / 0.25)
    assert all(c == pytest.approx(0.25, abs=0.02) for c in out[3:])
    # Turning left at 0.2 rad/s as it slides: the picture sweeps 0.2 rad/s faster, and the
    # turn, taken from the poses between the frames' times, is taken out again.
    out = _slide(ClosingMemory(), lambda k: 0.3 / 0.25 + 0.2, turn=0.2)
    assert all(c == pytest.approx(0.25, abs=0.02) for c in out[3:])
    assert all(c == pytest.approx(1.2) for c in _slide(ClosingMemory(), lambda k: 0.2, turn=0.2))
    # Turning at 0.5 rad/s: nothing is made of the sweep.
    out = _slide(ClosingMemory(), lambda k: 0.3 / 0.25 + 0.5, turn=0.5)
    assert all(c == pytest.approx(1.2) for c in out)
    # A wall 2 m off sweeps slowly: the reading stands. So does a person in the window (who
    # walks on their own), and a far reading (the witness only checks what NSIDORA sees near).
    assert all(c == pytest.approx(1.2) for c in _slide(ClosingMemory(), lambda k: 0.3 / 2.0))
    assert all(c == 2.0 for c in _slide(ClosingMemory(), lambda k: 0.3 / 0.25, centre=2.0))
    mem = ClosingMemory()
    people = []
    for k in range(8):
        d = replace(WindowDistances(k / 15, 3.0, 1.2, 3.0, "test", people=(False, True, False)),
                    sweep=0.3 / 0.25)
        people.append(mem(d, Pose(k / 15, 2.0, 0.02 * k, 1.0, 0.0, 0.0, 0.3, 0)).centre)
    assert all(c == pytest.approx(1.2) for c in people)


class _Fixed(ObstacleModel):
    """The network's part: the same three distances on every frame."""
    name = "fixed"

    def __call__(self, frame):
        return WindowDistances(frame.t, 3.0, 0.8, 3.0, self.name)


def _flag_turns_on(field):
    """``--field`` (dashes) is off by default and turns FlightConfig.field on, in
    ``eval missions`` and ``fly``."""
    flag = "--" + field.replace("_", "-")
    for argv, on in ((["eval", "missions"], False), (["eval", "missions", flag], True),
                     (["fly", "--to", "room235", "--dry-run", flag], True)):
        assert getattr(_flight_config(build_parser().parse_args(argv)), field) == on

def test_the_wrapper_stamps_each_reading_with_the_sweep_and_the_flag_turns_it_on():
    from groundstation.perception.parallax import WithParallax

    model, scene = WithParallax(_Fixed()), _scene(5)
    out = [model(Frame(k / 15, _view(scene, 4.0 * k), k, "test")) for k in range(4)]
    assert model.name == "fixed" and model.threaded and not model.exact
    assert all(d.as_tuple() == (3.0, 0.8, 3.0) for d in out)
    assert out[0].sweep is None and out[-1].sweep == pytest.approx(4.0 / FOCAL * 15, abs=0.06)
    _flag_turns_on("parallax")


def test_off_the_axis_the_sweep_is_taken_at_the_window_bearing():
    from groundstation.perception.parallax import SIDE_BEARING
    b = -SIDE_BEARING  # the right window's middle
    # Sliding right at 0.3 m/s, a box corner 0.3 m off along the right window's middle moves
    # left across the picture at 0.3 cos b / 0.3 rad/s; a pixel there spans cos² b as much.
    sweep = -(0.3 * math.cos(b) / 0.3) / math.cos(b) ** 2
    assert parallax_distance(sweep, -0.3, 0.0, bearing_rad=b) == pytest.approx(0.3)
    # Moving forward and right along that bearing, it stays where it is: no distance in it.
    assert parallax_distance(0.0, -0.3, 0.0, forward_m_s=0.6, bearing_rad=b) == math.inf


def test_a_box_beside_the_slide_is_brought_near_in_its_side_window():
    from groundstation.control.closing import ClosingMemory
    from groundstation.perception.parallax import SIDE_BEARING
    b = -SIDE_BEARING
    near = -(0.3 * math.cos(b) / 0.3) / math.cos(b) ** 2  # a face 0.3 m off, sliding right
    far = near * 0.3 / 2.0  # the same 2 m off

    def slide(right_sweep, v=-0.3, people=(False, False, False)):
        mem, out = ClosingMemory(), []
        for k in range(10):
            t = k / 15
            d = replace(WindowDistances(t, 3.0, 3.0, 1.5, "test", people),
                        side_sweeps=(None, right_sweep))
            for j in range(4):
                tt = t + j / 60
                r = mem(d, Pose(tt, 2.0, v * tt, 1.0, 0.0, 0.0, v, 0))
            out.append(r)
        return out

    out = slide(near)
    assert all(r.right == pytest.approx(0.3, abs=0.02) for r in out[3:])
    assert all(r.left == 3.0 and r.centre == 3.0 for r in out)
    assert all(r.right == 1.5 for r in slide(far))  # far: NSIDORA's reading stands
    assert all(r.right == 1.5 for r in slide(near, people=(False, False, True)))
    assert all(r.right == 1.5 for r in slide(near * 0.05 / 0.3, v=-0.05))  # hovering


def test_the_side_wrapper_stamps_both_side_windows_sweeps_and_the_flag_turns_it_on():
    from groundstation.perception.parallax import WithSideParallax

    model, scene = WithSideParallax(_Fixed()), _scene(6)
    out = [model(Frame(k / 15, _view(scene, -3.0 * k), k, "test")) for k in range(4)]
    assert out[0].side_sweeps == (None, None) and out[-1].as_tuple() == (3.0, 0.8, 3.0)
    assert out[-1].side_sweeps == pytest.approx((-3.0 / FOCAL * 15,) * 2, abs=0.06)
    _flag_turns_on("side_parallax")
