"""Workspace geometry: the pixel <-> world mapping and the input checks on pixels and angles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lgm_lite.world import IMAGE_SIZE, PIXEL_SIZE, Workspace, WorldError
from lgm_lite.world.geometry import WORKSPACE_CENTER, WORKSPACE_SIZE, check_angle

RANGE_TEXT = f"0 <= row, col < {IMAGE_SIZE}"
LAST = IMAGE_SIZE - 1
CORNERS_AND_CENTRE = [(0, 0), (0, LAST), (LAST, 0), (LAST, LAST), (IMAGE_SIZE // 2, IMAGE_SIZE // 2)]


@pytest.fixture(scope="module")
def ws() -> Workspace:
    return Workspace()


def test_workspace_is_224_pixels_of_2mm_centred_in_front_of_the_robot(ws):
    assert ws.pixels == IMAGE_SIZE == 224
    assert ws.resolution == pytest.approx(PIXEL_SIZE) == pytest.approx(0.002)
    assert ws.size == pytest.approx(WORKSPACE_SIZE) == pytest.approx(0.448)
    assert (ws.x_min + ws.x_max) / 2 == pytest.approx(WORKSPACE_CENTER[0])
    assert (ws.y_min + ws.y_max) / 2 == pytest.approx(WORKSPACE_CENTER[1])


@pytest.mark.parametrize("pixel", CORNERS_AND_CENTRE)
def test_pixel_world_round_trip_on_corners_and_centre(ws, pixel):
    x, y = ws.pixel_to_world(*pixel)
    assert ws.contains(x, y)
    assert ws.world_to_pixel(x, y) == pixel
    # any point well inside the pixel maps back to it, not just its centre
    quarter = 0.45 * ws.resolution
    for dx in (-quarter, quarter):
        for dy in (-quarter, quarter):
            assert ws.world_to_pixel(x + dx, y + dy) == pixel


def test_pixel_centres_of_the_image_corners(ws):
    half = ws.resolution / 2
    assert ws.pixel_to_world(0, 0) == pytest.approx((ws.x_min + half, ws.y_max - half))
    assert ws.pixel_to_world(LAST, LAST) == pytest.approx((ws.x_max - half, ws.y_min + half))
    # the workspace centre is the shared corner of the four middle pixels
    assert ws.world_to_pixel(ws.center_x + 1e-6, ws.center_y - 1e-6) == (IMAGE_SIZE // 2, IMAGE_SIZE // 2)
    assert ws.world_to_pixel(ws.center_x - 1e-6, ws.center_y + 1e-6) == (IMAGE_SIZE // 2 - 1, IMAGE_SIZE // 2 - 1)


def test_image_axes_follow_top_view_conventions(ws):
    x0, y0 = ws.pixel_to_world(100, 100)
    x_right, y_right = ws.pixel_to_world(100, 101)  # next column: +x, same y
    x_down, y_down = ws.pixel_to_world(101, 100)  # next row: same x, -y
    assert (x_right - x0, y_right - y0) == pytest.approx((ws.resolution, 0.0))
    assert (x_down - x0, y_down - y0) == pytest.approx((0.0, -ws.resolution))


def test_round_trip_on_every_pixel_and_pixel_grid_agrees(ws):
    xs, ys = ws.pixel_grid()
    assert xs.shape == ys.shape == (IMAGE_SIZE, IMAGE_SIZE)
    for row in range(IMAGE_SIZE):
        for col in range(IMAGE_SIZE):
            x, y = ws.pixel_to_world(row, col)
            assert (xs[row, col], ys[row, col]) == pytest.approx((x, y), abs=1e-12)
            assert ws.world_to_pixel(x, y) == (row, col)


def test_world_to_pixel_reports_off_image_points_as_off_image_pixels(ws):
    row, col = ws.world_to_pixel(ws.x_max + 0.01, ws.y_max + 0.01)
    assert col >= IMAGE_SIZE and row < 0
    with pytest.raises(WorldError):
        ws.check_pixel((row, col))


@pytest.mark.parametrize("pixel", [(0, 0), (LAST, LAST), (5, 200), (np.int64(3), np.int64(7)), np.array([4, 9])])
def test_check_pixel_accepts_integer_pixels_on_the_image(ws, pixel):
    out = ws.check_pixel(pixel)
    assert out == (int(pixel[0]), int(pixel[1]))
    assert all(type(v) is int for v in out)


@pytest.mark.parametrize("pixel", [(-1, 0), (0, 224), (224, 5), (0, -3), (1000, 1000)])
def test_check_pixel_rejects_pixels_off_the_image(ws, pixel):
    with pytest.raises(WorldError) as info:
        ws.check_pixel(pixel)
    message = str(info.value)
    assert RANGE_TEXT in message
    rest = message.replace(RANGE_TEXT, "")
    for value in pixel:
        assert str(value) in rest, f"message {message!r} does not name the bad value {pixel!r}"
    assert "\n" not in message


NON_INTEGER_PIXELS = [(1.5, 2), (3, 0.25), (float("nan"), 4), (float("inf"), 0), "ab", "12", (1, 2, 3), (7,), None, 5]


@pytest.mark.parametrize("pixel", NON_INTEGER_PIXELS, ids=repr)
def test_check_pixel_rejects_non_integer_pixels_with_world_error_naming_the_value(ws, pixel):
    with pytest.raises(WorldError) as info:
        ws.check_pixel(pixel)
    message = str(info.value)
    assert repr(pixel) in message, f"message {message!r} does not name the bad value"
    assert "\n" not in message


@pytest.mark.parametrize("pixel", [(1.5, 2), "ab"], ids=repr)
def test_check_pixel_message_for_non_integer_pixels_gives_the_valid_range(ws, pixel):
    with pytest.raises(WorldError) as info:
        ws.check_pixel(pixel)
    message = str(info.value)
    assert RANGE_TEXT in message, f"message {message!r} does not give the valid range {RANGE_TEXT!r}"


def test_world_error_is_a_value_error():
    assert issubclass(WorldError, ValueError)


@pytest.mark.parametrize("angle", [0, 0.5, -3.0, np.float32(1.25), 10.0])
def test_check_angle_accepts_finite_numbers(angle):
    value = check_angle(angle)
    assert type(value) is float
    assert value == pytest.approx(float(angle))


@pytest.mark.parametrize("angle", [math.nan, math.inf, -math.inf, np.float64("nan"), "abc", None, [0.1]], ids=repr)
def test_check_angle_rejects_non_finite_or_non_numbers_naming_the_value(angle):
    with pytest.raises(WorldError) as info:
        check_angle(angle)
    message = str(info.value)
    assert repr(angle) in message or str(angle) in message, f"message {message!r} does not name {angle!r}"
    assert "finite" in message
