"""TCS230 model: materials, texture, footprint mixing, scaling, quantisation, LEDs."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from floorcal.log.session import ColourSamples
from floorcal.sim.colour import (
    BANDS,
    FULL_SCALE_HZ,
    MATERIAL_NAMES,
    MATERIALS,
    ColourSensorConfig,
    TextureField,
    material_weights,
    ou_noise,
    sensor_points,
    simulate_colour,
)
from floorcal.sim.trajectory import TruePath
from floorcal.sim.world import World, default_world, single_floor_world

DURATION = 40.0


def straight_path(duration: float, speed: float = 0.08, start=(0.6, 0.5, np.pi / 2)) -> TruePath:
    dt = 0.001
    n = round(duration / dt)
    s = speed * dt * np.arange(n + 1)
    x0, y0, yaw = start
    return TruePath(
        dt=dt,
        x=x0 + s * np.cos(yaw),
        y=y0 + s * np.sin(yaw),
        yaw=np.full(n + 1, yaw),
        v=np.full(n, speed),
        w=np.zeros(n),
        kind=np.ones(n, dtype=np.int8),
        label_index=np.zeros(n, dtype=np.int64),
    )


def drive(material: str, config: ColourSensorConfig | None = None, seed: int = 0) -> ColourSamples:
    world = single_floor_world(default_world(), material)
    path = straight_path(DURATION)
    return simulate_colour(
        world, config or ColourSensorConfig(), path, DURATION, 0.0, np.random.default_rng(seed)
    )


@pytest.fixture(scope="module")
def means() -> dict[str, np.ndarray]:
    return {m: drive(m).rgbc.astype(np.float64).mean(axis=0) for m in MATERIAL_NAMES}


def test_the_six_paper_materials() -> None:
    assert MATERIAL_NAMES == ("carpet1", "lino", "carpet2", "marble", "carpet3", "blue_rubber")
    for material in MATERIALS.values():
        for band in BANDS[:3]:
            assert 0 < material.reflectance(band) < 1


def test_materials_read_as_their_colours(means: dict[str, np.ndarray]) -> None:
    red, blue, clear = 0, 2, 3
    assert means["blue_rubber"][blue] > 2 * means["blue_rubber"][red]
    assert means["carpet3"][red] > 1.5 * means["carpet3"][blue]
    assert max(means, key=lambda m: means[m][clear]) == "marble"
    for dark in ("carpet1", "carpet2"):
        assert means[dark][clear] < 0.2 * means["marble"][clear]


def test_the_two_dark_carpets_are_the_closest_pair(means: dict[str, np.ndarray]) -> None:
    def distance(a: str, b: str) -> float:
        return float(np.linalg.norm(np.log(means[a][:3]) - np.log(means[b][:3])))

    pairs = [(a, b) for i, a in enumerate(MATERIAL_NAMES) for b in MATERIAL_NAMES[i + 1 :]]
    closest = min(pairs, key=lambda pair: distance(*pair))
    assert set(closest) == {"carpet1", "carpet2"}
    assert distance("carpet1", "carpet2") > 0.05  # close, but not the same floor


def test_output_follows_the_reflectance_model() -> None:
    config = replace(
        ColourSensorConfig(),
        gain_noise=0.0,
        additive_noise_hz=0.0,
        height_std=0.0,
        led_drift_std=0.0,
        gate_time_s=0.002,
    )
    samples = drive("lino", config)
    lino = MATERIALS["lino"]
    expected_red = config.white_red_hz * lino.red + config.ambient_red_hz + config.dark_hz
    mean_red = samples.rgbc[:, 0].astype(np.float64).mean()
    assert mean_red == pytest.approx(expected_red, rel=0.02)  # texture averages out
    white = np.array([config.white_hz(b) for b in BANDS[:3]])
    rho_clear = np.dot(white, [lino.red, lino.green, lino.blue]) / white.sum()
    expected_clear = config.white_clear_hz * rho_clear + config.ambient_clear_hz
    assert samples.rgbc[:, 3].astype(np.float64).mean() == pytest.approx(expected_clear, rel=0.02)


def test_frequency_scaling_settings() -> None:
    full = drive("marble").rgbc.astype(np.float64).mean(axis=0)
    for scaling in (0.2, 0.02):
        config = replace(ColourSensorConfig(), scaling=scaling)
        scaled = drive("marble", config).rgbc.astype(np.float64).mean(axis=0)
        assert scaled == pytest.approx(scaling * full, rel=0.03)


def test_gate_time_quantises_and_full_scale_saturates() -> None:
    config = replace(ColourSensorConfig(), gate_time_s=0.002, white_clear_hz=2 * FULL_SCALE_HZ)
    samples = drive("marble", config)
    counts = samples.rgbc.astype(np.float64) * config.gate_time_s
    assert np.allclose(counts, np.round(counts), atol=1e-3)
    assert samples.rgbc.max() <= FULL_SCALE_HZ + 1 / config.gate_time_s
    assert samples.rgbc[:, 3].min() > 0.95 * FULL_SCALE_HZ  # clear saturates


def test_rate_stamps_and_leds() -> None:
    samples = drive("lino", replace(ColourSensorConfig(), led_off_every=10))
    assert samples.rgbc.dtype == np.float32 and samples.rgbc.shape == (len(samples), 4)
    assert np.diff(samples.stamps) == pytest.approx(np.full(len(samples) - 1, 0.01))
    assert len(samples) == pytest.approx(DURATION * 100, abs=1)
    off = ~samples.leds_on
    assert np.array_equal(np.flatnonzero(off) % 10, np.full(off.sum(), 9))
    lit = samples.rgbc[samples.leds_on].mean(axis=0)
    dark = samples.rgbc[off].mean(axis=0)
    assert np.all(dark < 0.05 * lit)  # only ambient light left
    assert dark[3] == pytest.approx(ColourSensorConfig().ambient_clear_hz, rel=0.5)
    assert drive("lino").leds_on.all()


def test_texture_is_spatially_correlated() -> None:
    rng = np.random.default_rng(0)
    field = TextureField(rng, length=0.004, waves=256)
    points = rng.uniform(0, 10, size=(20000, 2))
    values = field(points)
    assert np.std(values) == pytest.approx(1.0, abs=0.1)
    assert np.array_equal(field(points[:10]), values[:10])  # same spot, same reading
    near = field(points + np.array([0.0005, 0.0]))
    far = field(points + np.array([0.03, 0.0]))
    assert np.corrcoef(values, near)[0, 1] > 0.9
    assert abs(np.corrcoef(values, far)[0, 1]) < 0.1


def test_consecutive_samples_are_correlated_on_the_floor() -> None:
    red = drive("carpet1").rgbc[:, 0].astype(np.float64)
    red -= red.mean()
    lag1 = np.corrcoef(red[:-1], red[1:])[0, 1]  # 0.8 mm apart at 0.08 m/s
    lag50 = np.corrcoef(red[:-50], red[50:])[0, 1]  # 40 mm apart
    assert lag1 > 0.6
    assert abs(lag50) < 0.3


def test_ou_noise_statistics() -> None:
    rng = np.random.default_rng(1)
    noise = ou_noise(rng, 200_000, 0.01, 0.5, 0.2)
    assert np.std(noise) == pytest.approx(0.2, rel=0.05)
    lag = round(0.5 / 0.01)  # one time constant: correlation 1/e
    assert np.corrcoef(noise[:-lag], noise[lag:])[0, 1] == pytest.approx(np.exp(-1), abs=0.05)
    assert not ou_noise(rng, 10, 0.01, 0.5, 0.0).any()


def test_footprint_mixes_materials_by_area() -> None:
    world: World = default_world()  # boundary from (0, 2.8) to (4, 2.3)
    radius = 0.006
    x = 2.0
    boundary_y = 2.8 - 0.125 * x
    normal = np.array([0.125, 1.0]) / np.hypot(0.125, 1.0)  # towards blue_rubber
    offsets = np.array([-0.02, -radius, -radius / 2, 0.0, radius / 2, radius, 0.02])
    points = np.array([x, boundary_y]) + offsets[:, None] * normal
    weights = material_weights(world, points, radius)
    carpet = weights[:, MATERIAL_NAMES.index("carpet1")]
    rubber = weights[:, MATERIAL_NAMES.index("blue_rubber")]
    assert np.allclose(carpet + rubber, 1.0)
    assert carpet[0] == 1.0 and rubber[-1] == 1.0
    assert carpet[3] == pytest.approx(0.5, abs=1e-6)
    assert np.all(np.diff(rubber) >= 0)
    # Circular segment beyond a line at half the radius: (acos(u) - u sqrt(1 - u^2)) / pi.
    u = 0.5
    assert rubber[2] == pytest.approx((np.arccos(u) - u * np.sqrt(1 - u * u)) / np.pi, abs=1e-6)
    assert rubber[1] == pytest.approx(0.0, abs=1e-6)


def test_crossing_a_boundary_blends_the_readings() -> None:
    world = default_world()
    config = replace(ColourSensorConfig(), rate_hz=1000.0, gate_time_s=0.0002, gain_noise=0.0)
    path = straight_path(10.0, speed=0.02, start=(2.0, 2.45, np.pi / 2))  # across y = 2.55
    samples = simulate_colour(world, config, path, 10.0, 0.0, np.random.default_rng(0))
    blue = samples.rgbc[:, 2].astype(np.float64)
    y = 2.45 + 0.02 * samples.stamps
    carpet_blue = blue[y < 2.53].mean()
    rubber_blue = blue[y > 2.57].mean()
    assert rubber_blue > 3 * carpet_blue
    straddling = blue[np.abs(y - 2.55) < 0.0015]
    assert np.all((straddling > carpet_blue * 1.3) & (straddling < rubber_blue * 0.8))


def test_sensor_mount_offset() -> None:
    path = straight_path(1.0, start=(1.0, 1.0, np.pi / 2))
    points = sensor_points(path, np.array([0.0]), 0.1, 0.05)
    # Facing +y: robot x-axis is world +y, robot y-axis is world -x.
    assert points[0] == pytest.approx([0.95, 1.1])


def test_rocking_adds_common_brightness_noise() -> None:
    steady = replace(ColourSensorConfig(), height_std=0.0)
    rocking = replace(ColourSensorConfig(), height_std=0.0005)
    a = drive("lino", steady).rgbc.astype(np.float64)
    b = drive("lino", rocking).rgbc.astype(np.float64)
    assert np.std(b[:, 3]) > 1.5 * np.std(a[:, 3])
    ratio_a = np.std(a[:, 0] / a[:, 3])
    ratio_b = np.std(b[:, 0] / b[:, 3])
    assert ratio_b == pytest.approx(ratio_a, rel=0.3)  # chromaticity barely changes


def test_deterministic_for_a_seed() -> None:
    assert np.array_equal(drive("carpet2", seed=3).rgbc, drive("carpet2", seed=3).rgbc)
    assert not np.array_equal(drive("carpet2", seed=3).rgbc, drive("carpet2", seed=4).rgbc)


def test_footprint_texture_is_the_disc_average_of_the_point_texture() -> None:
    length, radius = 0.004, 0.006
    point = TextureField(np.random.default_rng(3), length, waves=64)
    seen = TextureField(np.random.default_rng(3), length, waves=64, footprint_radius=radius)
    centres = np.random.default_rng(4).uniform(0.0, 1.0, size=(20, 2))
    # Quadrature over the disc: polar grid, midpoint rule, area-weighted.
    r_edges = np.linspace(0.0, radius, 61)
    r = 0.5 * (r_edges[1:] + r_edges[:-1])
    theta = np.linspace(0.0, 2 * np.pi, 181)[:-1]
    rr, tt = np.meshgrid(r, theta)
    offsets = np.stack([rr * np.cos(tt), rr * np.sin(tt)], axis=-1).reshape(-1, 2)
    area = (rr * np.diff(r_edges)[None, :]).reshape(-1)
    averaged = [np.sum(point(c + offsets) * area) / np.sum(area) for c in centres]
    assert np.allclose(seen(centres), averaged, atol=2e-3)
    # The footprint smooths: a 4 mm texture seen through a 6 mm disc keeps ~2/3 of its std.
    spots = np.random.default_rng(5).uniform(0.0, 10.0, size=(20000, 2))
    ratio = np.std(seen(spots)) / np.std(point(spots))
    assert 0.5 < ratio < 0.8
