"""TCS230 colour-sensor model: six floor materials seen through four filters.

Per filter b (red, green, blue, clear) and sample, the converter's output is

    f_b = s * clip(f_dark + led * W_b * rho_b(x) * (h0 / h)^2 * (1 + d_led) + A_b, 0, F)

with ``s`` the S0/S1 scaling (2 %, 20 % or 100 %), ``W_b`` the response (Hz at
100 %) to a white reflector at the mount height ``h0`` with the LEDs on,
``rho_b(x)`` the floor reflectance averaged over the sensor's footprint at x
(material mean x spatial texture, area-mixed across region boundaries), ``h`` the actual
height (the robot rocks), ``d_led`` a slow LED brightness drift, ``A_b`` the
ambient light leaking under the robot, ``F`` = 600 kHz the full scale. Gain and
additive noise are added, then the host-side counter measures the frequency by
counting edges during a gate time, which quantises it to 1 / gate. All
parameters are in :class:`ColourSensorConfig` and documented in docs/simulator.md.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np

from floorcal.log.session import ColourSamples
from floorcal.sim.planar import distance_to_segments

if TYPE_CHECKING:
    from floorcal.sim.trajectory import TruePath
    from floorcal.sim.world import World

BANDS = ("red", "green", "blue", "clear")
FULL_SCALE_HZ = 600_000.0  # TCS230 typical full-scale output at 100 % scaling
SCALINGS = (0.02, 0.2, 1.0)  # S0/S1 = (L, H), (H, L), (H, H); (L, L) is power-down


@dataclass(frozen=True)
class Material:
    """A floor surface: mean reflectance per band and its spatial texture."""

    name: str
    red: float  # mean diffuse reflectance seen through the red filter, 0..1
    green: float
    blue: float
    # Texture is a property of the floor, given at a point; the sensor sees its
    # footprint average, which is smoother (TextureField).
    texture: float  # relative std of brightness texture (all bands together)
    chroma: float  # relative std of per-band colour texture (independent per band)
    texture_length: float  # m, correlation length of the texture on the floor

    def reflectance(self, band: str) -> float:
        return float(getattr(self, band))


# The paper's six floors (Fig. 4). carpet1 and carpet2 are two dark carpets
# whose means differ by less than their texture, so they are the pair a
# classifier confuses (paper Table I); the others are well apart.
MATERIALS: Mapping[str, Material] = MappingProxyType(
    {
        "carpet1": Material("carpet1", 0.060, 0.062, 0.076, 0.08, 0.03, 0.004),
        "lino": Material("lino", 0.46, 0.40, 0.29, 0.03, 0.01, 0.015),
        "carpet2": Material("carpet2", 0.069, 0.064, 0.069, 0.08, 0.03, 0.004),
        "marble": Material("marble", 0.63, 0.62, 0.58, 0.06, 0.015, 0.020),
        "carpet3": Material("carpet3", 0.23, 0.13, 0.09, 0.07, 0.025, 0.005),
        "blue_rubber": Material("blue_rubber", 0.07, 0.12, 0.31, 0.025, 0.01, 0.008),
    }
)
MATERIAL_NAMES: tuple[str, ...] = tuple(MATERIALS)


@dataclass(frozen=True)
class ColourSensorConfig:
    """TCS230 on the robot's underside, read by the Arduino; units in the names."""

    rate_hz: float = 100.0  # RGBC sets per second
    scaling: float = 1.0  # S0/S1 output scaling: 0.02, 0.2 or 1.0
    gate_time_s: float = 0.00225  # counting window per filter (4 filters per set)
    time_offset_s: float = 0.004  # first set starts this long after t = 0
    stamp_jitter_s: float = 0.0  # std of host stamp jitter (0: exact period)
    mount_x: float = 0.0  # m, sensor position in the robot frame
    mount_y: float = 0.0
    mount_height: float = 0.010  # m above the floor at rest
    height_std: float = 0.0001  # m, rocking of the chassis (std)
    height_time_constant_s: float = 0.4  # correlation time of the rocking
    footprint_radius: float = 0.006  # m, radius of the floor patch the diodes see
    white_red_hz: float = 150_000.0  # response to a white reflector at 100 %, LEDs on
    white_green_hz: float = 135_000.0
    white_blue_hz: float = 165_000.0
    white_clear_hz: float = 450_000.0
    ambient_red_hz: float = 250.0  # light leaking under the robot, at 100 %
    ambient_green_hz: float = 220.0
    ambient_blue_hz: float = 180.0
    ambient_clear_hz: float = 700.0
    dark_hz: float = 2.0  # converter output in darkness, at 100 %
    gain_noise: float = 0.004  # relative std of per-sample photodiode/LED noise
    additive_noise_hz: float = 40.0  # std of additive noise at 100 %
    led_drift_std: float = 0.003  # relative std of slow LED brightness drift
    led_drift_time_constant_s: float = 20.0
    led_off_every: int = 0  # every Nth set is taken with the LEDs off (0: never)
    texture_waves: int = 48  # plane waves per random texture field

    def white_hz(self, band: str) -> float:
        return float(getattr(self, f"white_{band}_hz"))

    def ambient_hz(self, band: str) -> float:
        return float(getattr(self, f"ambient_{band}_hz"))


def ou_noise(rng: np.random.Generator, count: int, dt: float, tau: float, std: float) -> np.ndarray:
    """Stationary Ornstein-Uhlenbeck samples (std ``std``, correlation time ``tau``).

    White noise filtered by the AR(1) impulse response a^k, a = exp(-dt/tau),
    truncated at 8 tau and applied by FFT convolution (vectorised, no loop).
    """
    if count == 0 or std == 0.0:
        return np.zeros(count)
    a = float(np.exp(-dt / tau))
    taps = int(min(max(1, np.ceil(8 * tau / dt)), count + 1))
    kernel = a ** np.arange(taps)
    white = rng.standard_normal(count + taps - 1)
    size = 1 << int(np.ceil(np.log2(len(white) + taps)))
    filtered = np.fft.irfft(np.fft.rfft(white, size) * np.fft.rfft(kernel, size), size)
    out = filtered[taps - 1 : taps - 1 + count]
    return out * (std / np.sqrt(np.sum(kernel**2)))


class TextureField:
    """Stationary Gaussian random field with Gaussian correlation of length L.

    Random Fourier features: sqrt(2/K) sum_k a_k cos(w_k . x + p_k) with
    w_k ~ N(0, I/L^2), so the same floor spot always reads the same, whatever
    path gets there. With ``footprint_radius`` R > 0 the field is the one the
    diodes see: its mean over a disc of radius R around x. Averaging a plane
    wave over a disc scales it by the Airy factor a_k = 2 J1(|w_k| R) / (|w_k| R),
    so the average is exact and costs nothing; R = 0 gives the point field.
    """

    def __init__(
        self, rng: np.random.Generator, length: float, waves: int, footprint_radius: float = 0.0
    ) -> None:
        self.wave = rng.standard_normal((waves, 2)) / length
        self.phase = rng.uniform(0.0, 2.0 * np.pi, waves)
        self.amplitude = np.sqrt(2.0 / waves) * disc_average_factor(
            np.linalg.norm(self.wave, axis=1) * footprint_radius
        )

    def __call__(self, points: np.ndarray) -> np.ndarray:
        # Row-wise sum, not a BLAS matvec: one spot reads the same in any batch.
        return (np.cos(points @ self.wave.T + self.phase) * self.amplitude).sum(axis=1)


def disc_average_factor(kr: np.ndarray) -> np.ndarray:
    """2 J1(kr) / kr: the mean of cos(k . x) over a unit-weight disc of radius r, per kr."""
    from scipy import special  # 0.4 s to import: loaded only where the texture is averaged

    kr = np.asarray(kr, dtype=np.float64)
    safe = np.where(kr > 1e-8, kr, 1.0)
    return np.where(kr > 1e-8, 2.0 * special.j1(safe) / safe, 1.0)


@dataclass
class _MaterialTexture:
    brightness: TextureField
    chroma: dict[str, TextureField]  # red, green, blue


def make_textures(
    rng: np.random.Generator,
    materials: Mapping[str, Material],
    waves: int,
    footprint_radius: float,
) -> dict[str, _MaterialTexture]:
    """One texture per material, as seen through the footprint; drawn for all six
    in a fixed order (stable streams)."""
    textures = {}
    for name in MATERIAL_NAMES:
        length = materials[name].texture_length
        textures[name] = _MaterialTexture(
            brightness=TextureField(rng, length, waves, footprint_radius),
            chroma={b: TextureField(rng, length, waves, footprint_radius) for b in BANDS[:3]},
        )
    return textures


def _beyond_line_fraction(distance: np.ndarray, radius: float) -> np.ndarray:
    """Fraction of a disc's area beyond a straight line ``distance`` from its centre."""
    u = np.clip(distance / radius, 0.0, 1.0)
    return (np.arccos(u) - u * np.sqrt(1.0 - u * u)) / np.pi


def material_weights(world: World, points: np.ndarray, footprint_radius: float) -> np.ndarray:
    """(N, 6) area weights of each material (MATERIAL_NAMES order) under the footprint.

    The footprint is a disc; a region boundary near it is treated as a straight
    line, so the part of the disc beyond it is a circular segment.
    """

    region_index = world.region_index_at(points)
    region_index = np.where(region_index < 0, 0, region_index)  # on the wall line: any
    material_of_region = np.array([MATERIAL_NAMES.index(r.material) for r in world.regions])
    centre = material_of_region[region_index]
    weights = np.zeros((len(points), len(MATERIAL_NAMES)))
    for m in np.unique(material_of_region):
        away = centre != m
        if not away.any():
            continue
        edges = np.concatenate(
            [
                np.concatenate([r.polygon, np.roll(r.polygon, -1, axis=0)], axis=1)
                for r, rm in zip(world.regions, material_of_region, strict=True)
                if rm == m
            ]
        )
        distance = distance_to_segments(points[away], edges)
        weights[away, m] = _beyond_line_fraction(distance, footprint_radius)
    total_other = weights.sum(axis=1)
    scale = np.where(total_other > 1.0, 1.0 / np.maximum(total_other, 1e-12), 1.0)
    weights *= scale[:, None]
    weights[np.arange(len(points)), centre] += 1.0 - np.minimum(total_other, 1.0)
    return weights


def band_reflectance(
    band: str,
    points: np.ndarray,
    weights: np.ndarray,
    materials: Mapping[str, Material],
    textures: Mapping[str, _MaterialTexture],
) -> np.ndarray:
    """Reflectance seen through a red/green/blue filter at points, footprint-mixed."""
    rho = np.zeros(len(points))
    for m, name in enumerate(MATERIAL_NAMES):
        w = weights[:, m]
        used = w > 0
        if not used.any():
            continue
        material, texture = materials[name], textures[name]
        p = points[used]
        brightness = material.texture * texture.brightness(p)
        variation = brightness + material.chroma * texture.chroma[band](p)
        local = material.reflectance(band) * np.maximum(1.0 + variation, 0.05)
        rho[used] += w[used] * local
    return rho


def simulate_colour(
    world: World,
    config: ColourSensorConfig,
    path: TruePath,
    duration: float,
    epoch: float,
    rng: np.random.Generator,
    materials: Mapping[str, Material] = MATERIALS,
) -> ColourSamples:
    """RGBC frequency sets along the true path (see the module docstring)."""
    period = 1.0 / config.rate_hz
    count = int(np.floor((duration - config.time_offset_s - period) / period + 1e-9)) + 1
    count = max(count, 0)
    set_start = config.time_offset_s + period * np.arange(count)
    if config.stamp_jitter_s > 0:
        jitter = rng.normal(0.0, config.stamp_jitter_s, count)
        set_start = set_start + np.clip(jitter, -period / 4, period / 4)
    textures = make_textures(rng, materials, config.texture_waves, config.footprint_radius)
    height = config.mount_height + ou_noise(
        rng, count, period, config.height_time_constant_s, config.height_std
    )
    led_gain = 1.0 + ou_noise(
        rng, count, period, config.led_drift_time_constant_s, config.led_drift_std
    )
    leds_on = np.ones(count, dtype=bool)
    if config.led_off_every > 0:
        leds_on[config.led_off_every - 1 :: config.led_off_every] = False
    illumination = leds_on * led_gain * (config.mount_height / height) ** 2

    white_rgb = np.array([config.white_hz(b) for b in BANDS[:3]])
    rgbc = np.empty((count, 4))
    slot = period / len(BANDS)
    for i, band in enumerate(BANDS):
        # Each filter is read in its own quarter of the set, so at its own place.
        points = sensor_points(path, set_start + (i + 0.5) * slot, config.mount_x, config.mount_y)
        weights = material_weights(world, points, config.footprint_radius)
        if band == "clear":
            rgb = [band_reflectance(b, points, weights, materials, textures) for b in BANDS[:3]]
            rho = np.tensordot(white_rgb / white_rgb.sum(), np.array(rgb), axes=1)
        else:
            rho = band_reflectance(band, points, weights, materials, textures)
        internal = (
            config.dark_hz + config.white_hz(band) * rho * illumination + config.ambient_hz(band)
        )
        internal = internal * (1.0 + config.gain_noise * rng.standard_normal(count))
        internal = internal + config.additive_noise_hz * rng.standard_normal(count)
        output_hz = config.scaling * np.clip(internal, 0.0, FULL_SCALE_HZ)
        # Edge counting in a gate of length T with a random phase: unbiased, step 1/T.
        edges = np.floor(output_hz * config.gate_time_s + rng.uniform(0.0, 1.0, count))
        rgbc[:, i] = edges / config.gate_time_s

    return ColourSamples(
        stamps=epoch + set_start + 0.5 * period,
        rgbc=rgbc.astype(np.float32),
        leds_on=leds_on,
    )


def sensor_points(path: TruePath, times: np.ndarray, mount_x: float, mount_y: float) -> np.ndarray:
    """World position (N, 2) of a point fixed at (mount_x, mount_y) in the robot frame."""
    x, y, yaw = path.pose_at(times)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([x + c * mount_x - s * mount_y, y + s * mount_x + c * mount_y], axis=1)
