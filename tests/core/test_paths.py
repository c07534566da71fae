"""Desired paths: the minimum-jerk law, each path's geometry, waypoint CSV parsing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vgc_core import (
    CirclePath,
    Geometry,
    InvalidParameter,
    LinePath,
    SpiralPath,
    StepPath,
    WaypointPath,
    load_waypoints_csv,
    parse_waypoints_csv,
    tip_position,
)
from vgc_core.paths import min_jerk


@pytest.fixture
def tip_of(geometry: Geometry):
    return lambda psi: tip_position(geometry, psi)


def _times(duration: float, rate: float = 1000.0) -> np.ndarray:
    """Sample times 0 .. duration inclusive."""
    return np.arange(int(round(duration * rate)) + 1) / rate


def _assert_velocity_is_derivative(samples, tol: float) -> None:
    """The sampled velocity is the time derivative of the sampled position."""
    dt = samples.t[1] - samples.t[0]
    numeric = (samples.position[2:] - samples.position[:-2]) / (2 * dt)
    np.testing.assert_allclose(samples.velocity[1:-1], numeric, atol=tol)


# ----------------------------------------------------------------------- min jerk


def test_min_jerk_endpoints_and_shape() -> None:
    s, ds = min_jerk(np.array([0.0, 1.0]))
    np.testing.assert_array_equal(s, [0.0, 1.0])
    np.testing.assert_array_equal(ds, [0.0, 0.0])
    # symmetric about the middle: half way at tau = 0.5, with the peak speed 30/16 there
    s, ds = min_jerk(np.array([0.5]))
    assert s[0] == pytest.approx(0.5)
    assert ds[0] == pytest.approx(30.0 / 16.0)


def test_min_jerk_is_monotone_and_ds_is_its_derivative() -> None:
    tau = np.linspace(0.0, 1.0, 2001)
    s, ds = min_jerk(tau)
    assert np.all(np.diff(s) >= 0.0)
    assert np.all(ds >= 0.0)
    h = tau[1] - tau[0]
    np.testing.assert_allclose(ds[1:-1], (s[2:] - s[:-2]) / (2 * h), atol=1e-5)


def test_min_jerk_clips_outside_the_unit_interval() -> None:
    s, ds = min_jerk(np.array([-0.5, -1e-9, 1.0 + 1e-9, 3.0]))
    np.testing.assert_array_equal(s, [0.0, 0.0, 1.0, 1.0])
    np.testing.assert_array_equal(ds, [0.0, 0.0, 0.0, 0.0])


# ----------------------------------------------------------------------- step


def test_step_moves_its_displacement_in_its_move_time_then_holds(tip_of) -> None:
    d = np.array([0.004, -0.003, 0.0])
    path = StepPath(start=(0.0, -0.05, 0.0, 0.05), displacement_m=tuple(d), move_time_s=0.2)
    t = _times(1.0)
    smp = path.sample(t, 1.0, tip_of)
    x0 = tip_of(np.array(path.start))
    np.testing.assert_allclose(smp.position[0], x0, atol=1e-15)
    at_end = t >= 0.2 - 1e-12
    np.testing.assert_allclose(smp.position[at_end], np.tile(x0 + d, (at_end.sum(), 1)), atol=1e-15)
    np.testing.assert_array_equal(smp.velocity[at_end], 0.0)
    # still moving just before the move time, and every sample on the segment x0 -> x0 + d
    assert np.linalg.norm(smp.velocity[np.searchsorted(t, 0.19)]) > 0.0
    off = smp.position - x0
    along = off @ d / (d @ d)
    np.testing.assert_allclose(off, along[:, None] * d, atol=1e-15)
    assert np.all((along >= 0.0) & (along <= 1.0 + 1e-12))
    _assert_velocity_is_derivative(smp, tol=1e-4)


def test_step_direction_is_constant_and_unit(tip_of) -> None:
    d = (0.0, 0.006, -0.008)
    smp = StepPath(displacement_m=d).sample(_times(0.5), 0.5, tip_of)
    expected = np.array(d) / math.hypot(*d)
    np.testing.assert_allclose(smp.direction, np.tile(expected, (smp.t.size, 1)), atol=1e-15)


def test_step_rejects_a_zero_move() -> None:
    with pytest.raises(InvalidParameter, match="displacement_m"):
        StepPath(displacement_m=(0.0, 0.0, 0.0))


# ----------------------------------------------------------------------- line


def test_line_runs_from_the_start_tip_to_the_end_tip(tip_of) -> None:
    path = LinePath()
    t = _times(2.0)
    smp = path.sample(t, 2.0, tip_of)
    a = tip_of(np.array(path.start))
    b = tip_of(np.array(path.end))
    np.testing.assert_allclose(smp.position[0], a, atol=1e-15)
    np.testing.assert_allclose(smp.position[-1], b, atol=1e-15)
    np.testing.assert_array_equal(smp.velocity[[0, -1]], 0.0)
    # every sample on the segment, direction its unit vector
    off = smp.position - a
    along = off @ (b - a) / ((b - a) @ (b - a))
    np.testing.assert_allclose(off, along[:, None] * (b - a), atol=1e-14)
    unit = (b - a) / np.linalg.norm(b - a)
    np.testing.assert_allclose(smp.direction, np.tile(unit, (t.size, 1)), atol=1e-15)
    _assert_velocity_is_derivative(smp, tol=1e-5)


def test_line_with_the_same_tip_at_both_ends_is_refused(tip_of) -> None:
    cfg = (0.1, 0.0, 0.1, 0.0)
    with pytest.raises(InvalidParameter, match="end"):
        LinePath(start=cfg, end=cfg).sample(_times(1.0), 1.0, tip_of)


# ----------------------------------------------------------------------- circle


def test_circle_is_a_horizontal_circle_that_closes(tip_of) -> None:
    path = CirclePath()
    t = _times(3.0)
    smp = path.sample(t, 3.0, tip_of)
    c = path.centre(tip_of)
    x0 = tip_of(np.array(path.start))
    radial = smp.position - c
    np.testing.assert_allclose(np.linalg.norm(radial, axis=1), path.radius_m, atol=1e-14)
    np.testing.assert_allclose(smp.position[:, 2], x0[2], atol=1e-15)
    np.testing.assert_allclose(smp.position[0], x0, atol=1e-14)
    np.testing.assert_allclose(smp.position[-1], x0, atol=1e-14)  # one full turn
    # it really goes round: the samples reach the far side of the circle
    assert np.max(np.linalg.norm(smp.position - x0, axis=1)) == pytest.approx(
        2 * path.radius_m, abs=1e-6
    )
    _assert_velocity_is_derivative(smp, tol=1e-4)


def test_circle_centre_lies_from_the_start_tip_towards_the_axis(tip_of) -> None:
    path = CirclePath(radius_m=0.03)
    x0 = tip_of(np.array(path.start))
    c = path.centre(tip_of)
    assert c[2] == pytest.approx(x0[2], abs=1e-15)
    step = (c - x0)[:2]
    outward = x0[:2] / np.linalg.norm(x0[:2])
    assert np.linalg.norm(step) == pytest.approx(0.03, abs=1e-15)
    # anti-parallel to the start tip's horizontal offset: towards the axis
    np.testing.assert_allclose(step, -0.03 * outward, atol=1e-15)
    assert np.linalg.norm(c[:2]) == pytest.approx(np.linalg.norm(x0[:2]) - 0.03, abs=1e-15)


def test_circle_from_the_axis_puts_its_centre_along_minus_x(tip_of) -> None:
    path = CirclePath(start=(0.0, 0.0, 0.0, 0.0), radius_m=0.05)
    c = path.centre(tip_of)
    np.testing.assert_allclose(c, tip_of(np.zeros(4)) + [-0.05, 0.0, 0.0], atol=1e-15)


def test_circle_tangent_is_unit_perpendicular_and_counter_clockwise(tip_of) -> None:
    path = CirclePath()
    smp = path.sample(_times(2.0), 2.0, tip_of)
    c = path.centre(tip_of)
    radial = smp.position - c
    np.testing.assert_allclose(np.linalg.norm(smp.direction, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(np.sum(radial * smp.direction, axis=1), 0.0, atol=1e-15)
    np.testing.assert_array_equal(smp.direction[:, 2], 0.0)
    # counter-clockwise seen from above: radial x tangent points up
    assert np.all(np.cross(radial, smp.direction)[:, 2] > 0.0)
    # where it moves, the velocity is along the tangent
    moving = np.linalg.norm(smp.velocity, axis=1) > 1e-9
    unit_v = smp.velocity[moving] / np.linalg.norm(smp.velocity[moving], axis=1, keepdims=True)
    np.testing.assert_allclose(unit_v, smp.direction[moving], atol=1e-9)


# ----------------------------------------------------------------------- spiral


def test_spiral_radius_and_height_go_from_start_to_end_values(tip_of) -> None:
    path = SpiralPath(radius_start_m=0.03, radius_end_m=0.12, z_start_m=0.84, z_end_m=0.8)
    t = _times(5.0)
    smp = path.sample(t, 5.0, tip_of)
    r = np.linalg.norm(smp.position[:, :2], axis=1)
    z = smp.position[:, 2]
    assert r[0] == pytest.approx(0.03, abs=1e-15)
    assert r[-1] == pytest.approx(0.12, abs=1e-15)
    assert z[0] == pytest.approx(0.84, abs=1e-15)
    assert z[-1] == pytest.approx(0.8, abs=1e-15)
    assert np.all(np.diff(r) >= -1e-15) and np.all(np.diff(z) <= 1e-15)
    # radius and height change together (both linear in the same s)
    np.testing.assert_allclose((r - 0.03) / 0.09, (0.84 - z) / 0.04, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(smp.direction, axis=1), 1.0, atol=1e-14)
    np.testing.assert_array_equal(smp.velocity[[0, -1]], 0.0)
    _assert_velocity_is_derivative(smp, tol=1e-3)


def test_spiral_makes_its_turns(tip_of) -> None:
    path = SpiralPath(turns=2.0)
    smp = path.sample(_times(4.0), 4.0, tip_of)
    angle = np.unwrap(np.arctan2(smp.position[:, 1], smp.position[:, 0]))
    assert angle[-1] - angle[0] == pytest.approx(2 * 2 * math.pi, abs=1e-9)


# ----------------------------------------------------------------------- waypoints

_PTS = ((0.1, 0.0, 0.8), (0.1, 0.03, 0.8), (0.1, 0.03, 0.76))  # segments 30 mm and 40 mm


def test_waypoints_visit_each_point_at_its_knot_and_stop_there(tip_of) -> None:
    path = WaypointPath(points_m=_PTS)
    duration = 1.4
    knots = path.knot_times(duration)
    # without times, each segment gets a share proportional to its length
    np.testing.assert_allclose(knots, [0.0, 0.03 / 0.07 * duration, duration], atol=1e-15)
    smp = path.sample(knots, duration, tip_of)
    np.testing.assert_allclose(smp.position, np.array(_PTS), atol=1e-15)
    np.testing.assert_array_equal(smp.velocity, 0.0)
    # half way through each segment in time, half way along it
    mid = (knots[:-1] + knots[1:]) / 2
    smp = path.sample(mid, duration, tip_of)
    pts = np.array(_PTS)
    np.testing.assert_allclose(smp.position, (pts[:-1] + pts[1:]) / 2, atol=1e-14)
    seg = np.diff(pts, axis=0)
    np.testing.assert_allclose(
        smp.direction, seg / np.linalg.norm(seg, axis=1, keepdims=True), atol=1e-15
    )


def test_waypoint_times_are_honoured_and_the_last_point_held(tip_of) -> None:
    times = (0.0, 0.2, 1.0)
    path = WaypointPath(points_m=_PTS, times_s=times)
    np.testing.assert_array_equal(path.knot_times(3.0), times)
    t = _times(2.0)
    smp = path.sample(t, 2.0, tip_of)
    for point, when in zip(_PTS, times, strict=True):
        k = int(round(when * 1000))
        np.testing.assert_allclose(smp.position[k], point, atol=1e-15)
        np.testing.assert_array_equal(smp.velocity[k], 0.0)
    after = t >= 1.0
    np.testing.assert_allclose(smp.position[after], np.tile(_PTS[-1], (after.sum(), 1)), atol=1e-15)
    np.testing.assert_array_equal(smp.velocity[after], 0.0)
    # the first segment is covered in 0.2 s: moving in between
    assert np.linalg.norm(smp.velocity[100]) > 0.0
    _assert_velocity_is_derivative(smp, tol=1e-3)


@pytest.mark.parametrize(
    "times",
    [(0.1, 0.2, 1.0), (0.0, 0.5, 0.5), (0.0, 0.6, 0.4), (0.0, 1.0), (0.0, float("nan"), 1.0)],
)
def test_bad_waypoint_times_are_refused(times) -> None:
    with pytest.raises(InvalidParameter, match="times_s"):
        WaypointPath(points_m=_PTS, times_s=times)


def test_waypoints_need_two_distinct_consecutive_points() -> None:
    with pytest.raises(InvalidParameter, match="at least 2 points"):
        WaypointPath(points_m=((0.1, 0.0, 0.8),))
    with pytest.raises(InvalidParameter, match=r"points_m\[2\]"):
        WaypointPath(points_m=((0.1, 0.0, 0.8), (0.1, 0.0, 0.7), (0.1, 0.0, 0.7)))


# ----------------------------------------------------------------------- CSV


def test_csv_with_xyz_header_comments_and_blank_lines() -> None:
    text = "# my points\n\nx, y, z\n0.1,0,0.8\n\n# middle\n0.1,0.03,0.8\n0.1,0.03,0.76\n"
    path = parse_waypoints_csv(text)
    assert path.points_m == _PTS
    assert path.times_s is None


def test_csv_with_time_column() -> None:
    text = "T,X,Y,Z\n0,0.1,0,0.8\n0.5,0.1,0.03,0.8\n2.5,0.1,0.03,0.76\n"
    path = parse_waypoints_csv(text)
    assert path.points_m == _PTS
    assert path.times_s == (0.0, 0.5, 2.5)


def _csv_error(text: str) -> InvalidParameter:
    with pytest.raises(InvalidParameter) as info:
        parse_waypoints_csv(text)
    return info.value


def test_csv_bad_header_names_its_line() -> None:
    err = _csv_error("# header next\n\nx,y,w\n0.1,0,0.8\n0.1,0.03,0.8\n")
    assert "line 3" in str(err)
    assert "x,y,z" in str(err)


def test_csv_non_number_names_its_line() -> None:
    err = _csv_error("x,y,z\n0.1,0,0.8\n# note\n0.1,abc,0.8\n")
    assert "line 4" in str(err)
    assert "0.1,abc,0.8" in str(err)
    assert "number" in str(err)


@pytest.mark.parametrize("row", ["0.1,0.03", "0.1,0.03,0.8,0.5"])
def test_csv_wrong_column_count_names_its_line(row: str) -> None:
    err = _csv_error(f"x,y,z\n0.1,0,0.8\n\n{row}\n")
    assert "line 4" in str(err)
    assert "3 numbers" in str(err)


def test_csv_non_finite_value_names_its_line() -> None:
    err = _csv_error("x,y,z\n0.1,0,0.8\n0.1,inf,0.8\n")
    assert "line 3" in str(err)
    assert "finite" in str(err)


@pytest.mark.parametrize(("text", "count"), [("x,y,z\n0.1,0,0.8\n", 1), ("# c\nx,y,z\n\n", 0)])
def test_csv_with_fewer_than_two_points_is_refused(text: str, count: int) -> None:
    err = _csv_error(text)
    assert f"{count} point(s)" in str(err)
    assert "at least 2 points" in str(err)


@pytest.mark.parametrize("text", ["# only a comment\n\n", ""])
def test_csv_without_a_header_is_refused(text: str) -> None:
    err = _csv_error(text)
    assert "empty" in str(err)
    assert "header x,y,z or t,x,y,z" in str(err)


def test_csv_repeated_consecutive_point_names_its_line() -> None:
    err = _csv_error("# pts\nx,y,z\n0.1,0,0.8\n\n0.1,0.03,0.8\n0.1,0.03,0.8\n")
    assert "line 6" in str(err)
    assert "0.1,0.03,0.8" in str(err)
    assert "different from the one before" in str(err)


def test_csv_repeated_point_with_times_names_its_line() -> None:
    err = _csv_error("t,x,y,z\n0,0.1,0,0.8\n1,0.1,0,0.8\n2,0.1,0.03,0.8\n")
    assert "line 3" in str(err)
    assert "different from the one before" in str(err)


def test_csv_point_back_to_an_earlier_one_is_allowed() -> None:
    # only consecutive repeats are refused: going there and back is a valid path
    path = parse_waypoints_csv("x,y,z\n0.1,0,0.8\n0.1,0.03,0.8\n0.1,0,0.8\n")
    assert path.points_m[0] == path.points_m[2]


def test_load_csv_from_a_file(tmp_path) -> None:
    file = tmp_path / "pts.csv"
    file.write_text("x,y,z\n0.1,0,0.8\n0.1,0.03,0.8\n0.1,0.03,0.76\n", encoding="utf-8")
    assert load_waypoints_csv(file).points_m == _PTS
    assert load_waypoints_csv(str(file)).points_m == _PTS


def test_load_csv_with_a_byte_order_mark(tmp_path) -> None:
    # spreadsheets' "CSV UTF-8" export starts with U+FEFF
    file = tmp_path / "excel.csv"
    file.write_text("x,y,z\n0.1,0,0.8\n0.1,0.03,0.8\n0.1,0.03,0.76\n", encoding="utf-8-sig")
    assert load_waypoints_csv(file).points_m == _PTS


def test_load_csv_missing_file(tmp_path) -> None:
    missing = tmp_path / "nope.csv"
    with pytest.raises(InvalidParameter) as info:
        load_waypoints_csv(missing)
    assert info.value.name == "waypoints"
    assert "nope.csv" in str(info.value)
    assert "exists" in str(info.value)


def test_decimation_keeps_the_ends_strides_evenly_and_never_repeats_the_last_row():
    import numpy as np

    from vgc_core.paths import decimate_points

    pts = np.arange(10_001, dtype=float).reshape(-1, 1)
    kept = decimate_points(pts, 2000)
    assert len(kept) <= 2001 and kept[0, 0] == 0 and kept[-1, 0] == 10_000
    assert len(np.unique(np.diff(kept[:-1, 0]))) == 1  # one stride
    exact = decimate_points(np.arange(11, dtype=float).reshape(-1, 1), 5)
    assert exact[:, 0].tolist() == [0, 3, 6, 9, 10]  # the last row once, even off-stride
    on_stride = decimate_points(np.arange(10, dtype=float).reshape(-1, 1), 5)
    assert on_stride[:, 0].tolist() == [0, 2, 4, 6, 8, 9]
    ends_on_stride = decimate_points(np.arange(9, dtype=float).reshape(-1, 1), 5)
    assert ends_on_stride[:, 0].tolist() == [0, 2, 4, 6, 8]
    assert ends_on_stride.flags["C_CONTIGUOUS"]  # a strided view fails to encode (orjson)
    assert decimate_points(pts[:3], 2000).tolist() == pts[:3].tolist()  # short: untouched
