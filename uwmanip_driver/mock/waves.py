"""Irregular-wave kinematics for the mock arm (paper Eq. 19-20), pure numpy, no clock.

The sea surface is a sum of ``n_bands`` regular components taken from a JONSWAP or
Pierson-Moskowitz spectrum, with amplitudes a_i = sqrt(2 S(w_i) dw) and phases drawn from a
seeded generator, so a run is reproducible from its seed.  Each component is a deep-water
Airy wave; its particle velocity decays as exp(-k_i z) with depth z [m, positive down] and
k_i = w_i^2 / g.  As in the paper the flow is taken at one depth (the arm's base) and is
uniform over the arm, which is small against the dominant wavelength at the defaults.

Frames: x is horizontal in the arm's plane, y is vertical and positive up.  ``heading`` is
the angle between the wave direction and the arm's plane [rad]; only the in-plane part of
the horizontal velocity acts on the arm.  The tethered vehicle does not move, so the
frequency of encounter equals the wave frequency.
"""

from dataclasses import dataclass
import enum
import math

import numpy as np

from uwmanip_control.core.validation import ParameterError

GRAVITY = 9.81  # [m/s^2]


class Spectrum(str, enum.Enum):
    """Wave spectrum families."""

    JONSWAP = 'jonswap'
    PIERSON_MOSKOWITZ = 'pm'


@dataclass(frozen=True)
class WaveParameters:
    """Sea state.  Defaults: a sea state 2 with the paper's 0.2 m pool wave height.

    hs: significant wave height [m] (sea state 2 is 0.1-0.5 m).
    tp: peak period [s].
    depth: depth of the arm's base below the mean surface [m].
    n_bands: number of equally spaced frequency bands.
    spectrum: 'jonswap' (gamma = 3.3) or 'pm'.
    heading: wave direction against the arm's plane [rad], 0 = waves run in the plane.
    seed: seed of the random phases.
    w_min_ratio, w_max_ratio: band range as multiples of the peak frequency.
    """

    hs: float = 0.2
    tp: float = 3.0
    depth: float = 1.0
    n_bands: int = 50
    spectrum: Spectrum = Spectrum.JONSWAP
    gamma: float = 3.3
    heading: float = 0.0
    seed: int = 1
    w_min_ratio: float = 0.5
    w_max_ratio: float = 3.0

    def validate(self) -> None:
        """Raise ParameterError naming the first field that is out of range."""
        checks = (
            ('hs', self.hs, self.hs >= 0.0, '>= 0 m'),
            ('tp', self.tp, self.tp > 0.0, '> 0 s'),
            ('depth', self.depth, self.depth >= 0.0, '>= 0 m'),
            ('n_bands', self.n_bands, 1 <= self.n_bands <= 10000, 'in [1, 10000]'),
            ('gamma', self.gamma, self.gamma >= 1.0, '>= 1'),
            ('w_min_ratio', self.w_min_ratio, 0.0 < self.w_min_ratio < self.w_max_ratio,
             'in (0, w_max_ratio)'),
        )
        for name, value, ok, rule in checks:
            if not (ok and math.isfinite(float(value))):
                raise ParameterError(f'wave parameter {name}', value, rule)
        Spectrum(self.spectrum)


def pierson_moskowitz(w: np.ndarray, hs: float, wp: float) -> np.ndarray:
    """DNV form S(w) = 5/16 Hs^2 wp^4 w^-5 exp(-1.25 (w/wp)^-4) [m^2 s/rad]."""
    return 5.0 / 16.0 * hs ** 2 * wp ** 4 * w ** -5.0 * np.exp(-1.25 * (w / wp) ** -4.0)


def jonswap(w: np.ndarray, hs: float, wp: float, gamma: float = 3.3) -> np.ndarray:
    """JONSWAP with the DNV normalisation (1 - 0.287 ln gamma) [m^2 s/rad]."""
    sigma = np.where(w <= wp, 0.07, 0.09)
    peak = gamma ** np.exp(-((w - wp) ** 2) / (2.0 * sigma ** 2 * wp ** 2))
    return (1.0 - 0.287 * math.log(gamma)) * pierson_moskowitz(w, hs, wp) * peak


class WaveField:
    """Particle velocity [m/s] and acceleration [m/s^2] of the water at the arm.

    ``kinematics(t)`` is a pure function of time t [s].  Values on the grid t = i*grid_step
    are tabulated in chunks (by angle addition, ``_grid_chunk``) so that a fixed-step
    integrator pays a table look-up; other times are summed directly.
    """

    _CHUNK = 4096

    def __init__(self, params: WaveParameters, grid_step: float = 0.0005) -> None:
        params.validate()
        self.params = params
        self.grid_step = grid_step
        wp = 2.0 * math.pi / params.tp
        w = np.linspace(params.w_min_ratio * wp, params.w_max_ratio * wp, params.n_bands)
        dw = w[1] - w[0] if params.n_bands > 1 else wp
        if Spectrum(params.spectrum) is Spectrum.JONSWAP:
            s = jonswap(w, params.hs, wp, params.gamma)
        else:
            s = pierson_moskowitz(w, params.hs, wp)
        amp = np.sqrt(2.0 * s * dw)
        k = w ** 2 / GRAVITY
        rng = np.random.default_rng(params.seed)
        self.omega = w
        self.phase = rng.uniform(0.0, 2.0 * math.pi, params.n_bands)
        self.amplitude = amp
        self._vel = w * amp * np.exp(-k * params.depth)
        self._cos_heading = math.cos(params.heading)
        self._chunks: dict = {}
        self._steps = None  # cos and sin of (j grid_step omega), j < _CHUNK, built on use
        self._last_chunk = -1
        self._last_table: list = []

    def surface_hs(self) -> float:
        """Significant height of the synthesised sea, 4 sqrt(m0) [m]."""
        return float(4.0 * math.sqrt(0.5 * float(np.sum(self.amplitude ** 2))))

    def direct(self, t: np.ndarray) -> np.ndarray:
        """Sum the wave kinematics at times t [s] summed band by band (no table)."""
        arg = np.outer(t, self.omega) + self.phase
        sin_a = np.sin(arg)
        cos_a = np.cos(arg)
        v = self._vel
        wv = self.omega * v
        ux = (sin_a @ v) * self._cos_heading
        uy = cos_a @ v
        ax = (cos_a @ wv) * self._cos_heading
        ay = -(sin_a @ wv)
        return np.stack([ux, uy, ax, ay], axis=1)

    def _grid_chunk(self, chunk: int) -> np.ndarray:
        """Rows (ux, uy, ax, ay) of the grid points of one chunk, shape (_CHUNK, 4).

        By angle addition from the chunk's first point: sin(a + j w h) = sin a cos(j w h)
        + cos a sin(j w h), the second factors tabulated once per field.  No error
        accumulates; each value is within a few ulp of ``direct``, at a third of its cost.
        """
        if self._steps is None:
            jw = np.outer(np.arange(self._CHUNK) * self.grid_step, self.omega)
            self._steps = (np.cos(jw), np.sin(jw))
        cj, sj = self._steps
        a = self.omega * (chunk * self._CHUNK * self.grid_step) + self.phase
        sa, ca = np.sin(a), np.cos(a)
        sin_a = sj * ca
        sin_a += cj * sa
        cos_a = cj * ca
        cos_a -= sj * sa
        v = self._vel
        wv = self.omega * v
        return np.stack([(sin_a @ v) * self._cos_heading, cos_a @ v,
                         (cos_a @ wv) * self._cos_heading, -(sin_a @ wv)], axis=1)

    def grid_array(self, n_points: int) -> np.ndarray:
        """(ux, uy, ax, ay) rows of shape (4, n_points) at t = i grid_step: ``kinematics``.

        Built from the same chunks as the look-up table, so the values are the same floats.
        """
        chunks = -(-n_points // self._CHUNK)
        out = np.empty((4, chunks * self._CHUNK))
        for chunk in range(chunks):
            out[:, chunk * self._CHUNK:(chunk + 1) * self._CHUNK] = self._grid_chunk(chunk).T
        return out[:, :n_points]

    def kinematics(self, t: float) -> tuple:
        """Return (ux, uy, ax, ay) at time t [s]: in-plane horizontal and vertical (up)."""
        h = self.grid_step
        idx = round(t / h)
        if abs(idx * h - t) > 1e-9 or idx < 0:
            return tuple(float(x) for x in self.direct(np.array([t]))[0])
        chunk, offset = divmod(idx, self._CHUNK)
        if chunk == self._last_chunk:
            return self._last_table[offset]
        table = self._chunks.get(chunk)
        if table is None:
            if len(self._chunks) > 64:
                self._chunks.clear()
            table = [tuple(row) for row in self._grid_chunk(chunk).tolist()]
            self._chunks[chunk] = table
        self._last_chunk, self._last_table = chunk, table
        return table[offset]


@dataclass(frozen=True)
class SwayParameters:
    """Horizontal sway of the tethered vehicle in the arm's plane (a base-motion disturbance).

    x_b(t) = amplitude sin(2 pi t / period + phase) [m]: the arm's base moves with the
    vehicle, which the waves rock at their own frequency while its tether holds it in place.
    amplitude [m] >= 0, period [s] > 0, phase [rad].
    """

    amplitude: float = 0.0
    period: float = 1.0
    phase: float = 0.0

    def validate(self) -> None:
        """Raise ParameterError naming the first field that is out of range."""
        for name, value, ok, rule in (
                ('amplitude', self.amplitude, self.amplitude >= 0.0, '>= 0 m'),
                ('period', self.period, self.period > 0.0, '> 0 s'),
                ('phase', self.phase, True, 'finite')):
            if not (ok and math.isfinite(float(value))):
                raise ParameterError(f'sway parameter {name}', value, rule)


class SwayField:
    """The base's horizontal velocity [m/s] and acceleration [m/s^2], a pure function of t.

    Times within 1e-9 s of the grid t = i grid_step are evaluated at i grid_step exactly, as
    the wave table is, so every engine reads the same floats.
    """

    def __init__(self, params: SwayParameters, grid_step: float = 0.0005) -> None:
        params.validate()
        self.params = params
        self.grid_step = grid_step
        self.omega = 2.0 * math.pi / params.period

    def kinematics(self, t: float) -> tuple:
        """Return (v_b, a_b) at time t [s], along the arm's x axis."""
        h = self.grid_step
        idx = round(t / h)
        if abs(idx * h - t) <= 1e-9:
            t = idx * h
        p = self.params
        x = self.omega * t + p.phase
        return (p.amplitude * self.omega * math.cos(x),
                -p.amplitude * self.omega * self.omega * math.sin(x))
