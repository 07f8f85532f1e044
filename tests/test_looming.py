"""Time to contact from two frames (perception/looming.py) and its use in the flight."""
import math

import cv2
import numpy as np
import pytest

from groundstation.perception.looming import Looming, looming_distance

W, H, FOCAL = 256, 160, 128.0  # the FPV camera: 90° across 256 columns


def _texture(seed=0):
    rng = np.random.default_rng(seed)
    t = rng.integers(0, 256, (120, 120), np.uint8)
    return cv2.resize(cv2.GaussianBlur(t, (0, 0), 1.0), (1200, 1200),
                      interpolation=cv2.INTER_LINEAR)


def _view(texture, distance_m, shift_px=0.0, noise=0.0, rng=None):
    """A textured plane square to the camera ``distance_m`` away (1200 px of texture = 2 m of
    face), moved ``shift_px`` sideways in the picture."""
    scale = FOCAL / distance_m * 2.0 / texture.shape[1]  # picture pixels per texture pixel
    c = texture.shape[1] / 2
    M = np.float32([[scale, 0, W / 2 - scale * c + shift_px], [0, scale, H / 2 - scale * c]])
    img = cv2.warpAffine(texture, M, (W, H), flags=cv2.INTER_LINEAR).astype(np.float32)
    if noise:
        img += rng.normal(0, noise, img.shape)
    return cv2.cvtColor(np.clip(img, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)


@pytest.mark.parametrize("speed", [0.15, 0.3])
def test_a_face_approached_reads_its_distance_from_how_fast_it_grows(speed):
    tex, rng, fps = _texture(), np.random.default_rng(1), 15.0
    loom, found = Looming(), []
    for k in range(40):
        d = 1.0 - speed * k / fps
        rate = loom.update(k / fps, _view(tex, d, noise=4.0, rng=rng))
        if rate is not None:
            found.append((looming_distance(rate, speed), d))
    assert len(found) > 30
    for est, true in found:
        assert est == pytest.approx(true, rel=0.15, abs=0.03)


def test_a_turn_shifts_the_picture_without_making_it_grow():
    tex = _texture(2)
    loom = Looming()
    still = [loom.update(k / 15, _view(tex, 0.8, shift_px=3.0 * k)) for k in range(12)]
    assert all(r is None or abs(r) < 0.05 for r in still)  # 1/s: no contact within 20 s
    loom, found = Looming(), []  # turning while closing in: the shift is taken out
    for k in range(30):
        rate = loom.update(k / 15, _view(tex, 0.8 - 0.01 * k, shift_px=3.0 * k))
        if rate is not None:
            found.append((looming_distance(rate, 0.15), 0.8 - 0.01 * k))
    assert len(found) > 20 and all(e == pytest.approx(t, rel=0.15) for e, t in found)


def test_a_plain_face_and_a_torn_frame_give_no_rate():
    plain = np.full((H, W, 3), 128, np.uint8)
    loom = Looming()
    assert all(loom.update(k / 15, plain) is None for k in range(6))
    tex, rng, loom = _texture(3), np.random.default_rng(4), Looming()
    rates = []
    for k in range(12):
        img = _view(tex, 1.0 - 0.01 * k)
        if k == 6:
            img[40:80] = rng.integers(0, 256, img[40:80].shape, dtype=np.uint8)
        rates.append(loom.update(k / 15, img))
    # The median of three steps over the torn frame: no rate far from the truth.
    for k, r in enumerate(rates):
        if r is not None:
            assert looming_distance(r, 0.15) == pytest.approx(1.0 - 0.01 * k, rel=0.2)


def test_no_distance_without_closing_in():
    assert looming_distance(0.5, 0.02) == math.inf  # hovering: growth is not distance
    assert looming_distance(-0.3, 0.2) == math.inf  # shrinking: moving away
    assert looming_distance(None, 0.3) == math.inf
    assert looming_distance(0.5, 0.2) == pytest.approx(0.4)


def test_the_wrapper_stamps_each_reading_with_the_growth_and_leaves_it_as_it_is():
    from groundstation.perception import ObstacleModel
    from groundstation.perception.looming import WithLooming
    from groundstation.types import Frame, WindowDistances

    class Fixed(ObstacleModel):
        name = "fixed"

        def __call__(self, frame):
            return WindowDistances(frame.t, 3.0, 0.8, 3.0, self.name)

    model, tex = WithLooming(Fixed()), _texture(5)
    out = [model(Frame(k / 15, _view(tex, 0.6 - 0.01 * k), k, "test")) for k in range(8)]
    assert model.name == "fixed" and model.threaded and not model.exact
    assert all(d.as_tuple() == (3.0, 0.8, 3.0) for d in out)
    assert out[0].expansion is None  # one frame: nothing to compare
    rate = out[-1].expansion
    assert rate is not None and looming_distance(rate, 0.15) == pytest.approx(0.53, rel=0.15)
