"""A JR3 six-axis force-torque sensor: its own sample clock, low-pass filter, noise, saturation and counts.

The plant gives the true wrench in the sensor frame every sub-step (`step(wrench, dt)`, typically 10 kHz); the
sensor samples it on its own clock (default 8 kHz, the JR3 DSP rate), asynchronous to the plant: a phase
accumulator in exact integer arithmetic (ns x Hz) places sample k at k / sample_rate_hz, and a sample takes the
wrench of the plant sub-step (t, t + dt] that contains its instant.

Each sample: u = true wrench + bias + white noise (per-axis std, seeded numpy Generator), then the selected
low-pass filter:
- "none": the output is u.
- "first_order": y' = wc (u - y), wc = 2 pi cutoff_hz.
- "second_order": y'' + 2 zeta wc y' + wc^2 y = wc^2 u (zeta = damping_ratio, 0.7071 = Butterworth).
The filters are the exact discretisation of those analog low-passes fed by the samples through a hold (each
sample held until the next): the output at a sample instant equals the analog filter's response there, so a
step that the sensor first sees at sample k gives y(t_n) = step response at t_n - t_k exactly. Noise enters
before the filter, as in the real sensor, so a filter lowers it.

`read()` returns the latest sample as the bridge reports it: saturated at full scale, quantised to int16 counts
(+-16384 = full scale, conventions of teleop.drivers.jr3_codec), the u16 frame counter (samples taken, mod 2^16),
the error word and the decoded wrench. Error word (jr3_codec layout): bit i (i = 0..5, fx..mz) set when that
axis of the reported sample is beyond full scale (its counts clamped to +-16384); ERROR_SYSTEM_BUSY before the
first sample. The bits describe the reported sample, they are not latched.

`step_block` is the hot path: the plant's sub-steps of one control cycle at once, the samples among them filtered
in one matrix product; noise drawn in blocks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from teleop.controllers.second_order import SecondOrderZOH
from teleop.drivers import jr3_codec
from teleop.schema import spec, validate_instance

_NS_PER_S = 1_000_000_000
_NOISE_BLOCK = 2048  # samples of noise drawn at once (a quarter second at 8 kHz)
# sample schedules kept per (phase, sub-steps, dt): a plant step that is a whole number of sample periods
# (1 ms at 8 kHz) needs one; a step that is not cycles through a few, others are computed each time
_MAX_SCHEDULES = 64
_MAX_BLOCK = 64  # samples filtered in one product (8 per 1 ms control cycle at 8 kHz)

Vec6 = tuple[float, float, float, float, float, float]


@dataclass(frozen=True, kw_only=True)
class Jr3Params:
    """One JR3 sensor. Full scales are the sensor's own integers: forces [N], moments [dN m] (0.1 N m)."""

    full_scale_force_n: tuple[int, int, int] = spec(
        (200, 200, 400), ge=1, le=65535, doc="fx, fy, fz full scale [N] (a 200 N / 400 N sensor)"
    )
    full_scale_moment_dnm: tuple[int, int, int] = spec(
        (200, 200, 200), ge=1, le=65535, doc="mx, my, mz full scale [dN m]: 200 = 20 N m"
    )
    sample_rate_hz: int = spec(8000, ge=100, le=1_000_000, doc="the sensor's internal sample rate")
    filter: Literal["none", "first_order", "second_order"] = spec("first_order", doc="low-pass on the samples")
    cutoff_hz: float = spec(500.0, gt=0, doc="filter cut-off, below half the sample rate (JR3 filter 1: 500 Hz)")
    damping_ratio: float = spec(0.7071, gt=0, le=10, doc="second-order filter only; 0.7071 = Butterworth")
    noise_std: Vec6 = spec(
        (0.02, 0.02, 0.04, 0.002, 0.002, 0.002), ge=0, doc="white noise per sample before the filter [N, N m]"
    )
    bias: Vec6 = spec((0.0,) * 6, doc="reading of the unloaded sensor, removed by zero() [N, N m]")
    seed: int = spec(0, ge=0, doc="seed of the noise generator")

    def __post_init__(self):
        validate_instance(self)
        if not self.cutoff_hz < 0.5 * self.sample_rate_hz:
            raise ValueError(
                f"cutoff_hz = {self.cutoff_hz!r}: must be below half of sample_rate_hz = {self.sample_rate_hz}"
            )


class Jr3Reading(NamedTuple):
    counts: np.ndarray  # (6,) int16, fx..mz, +-16384 = full scale
    frame_counter: int  # u16: samples taken, mod 2^16
    error_word: int  # jr3_codec.ERROR_* bits
    wrench: np.ndarray  # (6,) decoded counts [N, N m], sensor frame


def filter_matrix(kind: str, cutoff_hz: float, damping_ratio: float, sample_period_s: float) -> np.ndarray:
    """M (n, n + 6) of one sample of the filter: state_next = M @ [state; held input], n = 0, 6 or 12.

    The state is [y (6,)] (first order) or [y (6,), y' (6,)] (second order); exact zero-order-hold
    discretisation of the analog filter over one sample period [s].
    """
    eye = np.eye(6)
    wc = 2.0 * math.pi * cutoff_hz
    if kind == "none":
        return np.zeros((0, 6))
    if kind == "first_order":
        a = math.exp(-wc * sample_period_s)
        return np.hstack((a * eye, (1.0 - a) * eye))
    if kind == "second_order":
        z = SecondOrderZOH(np.ones(1), 2.0 * damping_ratio * wc, wc * wc, sample_period_s)
        b1, b2 = z.b1[0] * wc * wc, z.b2[0] * wc * wc  # the input u enters scaled by wc^2
        return np.vstack((
            np.hstack((z.a11[0] * eye, z.a12[0] * eye, b1 * eye)),
            np.hstack((z.a21[0] * eye, z.a22[0] * eye, b2 * eye)),
        ))
    raise ValueError(f"JR3 filter {kind!r}: allowed 'none', 'first_order', 'second_order'")


class Jr3Model:
    """The sensor, stepped by the plant with the true wrench; read by the simulated bridge or board."""

    def __init__(self, params: Jr3Params):
        self.params = params
        self.lsb = jr3_codec.lsb_per_count(params.full_scale_force_n, params.full_scale_moment_dnm)  # (6,)
        self.lsb.setflags(write=False)
        self._rate = params.sample_rate_hz
        self._noise_std = np.array(params.noise_std)
        self._bias = np.array(params.bias)
        self._set_filter(params.cutoff_hz)
        self.reset()

    def _set_filter(self, cutoff_hz: float) -> None:
        p = self.params
        self._m = filter_matrix(p.filter, cutoff_hz, p.damping_ratio, 1.0 / self._rate)
        self._ns = self._m.shape[0]
        self._blocks: dict[int, np.ndarray] = {}  # K -> the map of a block of K samples (_block_matrix)
        self._x = np.zeros(self._ns + 6 + 6 * _MAX_BLOCK)  # [z, u_prev, u_0 .. u_(K-1)] (see _filter)
        self._z_next = np.zeros(self._ns)
        self._input_views: dict[int, np.ndarray] = {}
        self._block_views: dict[int, tuple] = {}  # K -> (map, its input, z, u_prev, u_(K-1)) views (_filter)
        self.cutoff_hz = cutoff_hz

    def reset(self, wrench_sensor: np.ndarray | None = None) -> None:
        """Back to time zero, no sample taken, noise restarted from the seed; the filter at rest at the true
        wrench `wrench_sensor` (6,) [N, N m] (default zero).

        Starting at rest at the wrench the sensor carries (a tool's weight) avoids a start-up transient.
        """
        w = self._bias.copy()
        if wrench_sensor is not None:
            w += np.asarray(wrench_sensor, dtype=float)
        ns = self._ns
        x = self._x  # [z: the filter's state [y] or [y, y'] (empty without a filter), u_prev: the last input sample]
        x[:] = 0.0
        if ns:
            x[:6] = w
        x[ns:ns + 6] = w
        self._y = x[:6] if ns else w.copy()  # the filter's output at the latest sample (a view of z)
        self._phase = 0  # ns x Hz since the last sample
        self._dt_s = -1.0
        self._dt_ticks = 0
        self._count = 0
        self._schedules: dict[tuple[int, int, int], tuple[np.ndarray, int]] = {}
        self._offset = np.zeros(6)
        self._rng = np.random.default_rng(self.params.seed)
        self._noise = self._draw_noise()
        self._noise_i = 0

    def _draw_noise(self) -> np.ndarray:
        # bias folded in: one add per sample for both
        return self._rng.standard_normal((_NOISE_BLOCK, 6)) * self._noise_std + self._bias

    def set_cutoff(self, cutoff_hz: float) -> None:
        """Change the filter's cut-off [Hz] at run time (SET_FILTER), keeping its state; no effect on "none"."""
        if not 0.0 < cutoff_hz < 0.5 * self._rate:
            raise ValueError(f"JR3 cut-off {cutoff_hz!r} Hz: allowed 0 < cutoff < {0.5 * self._rate:g} Hz")
        self._set_filter(float(cutoff_hz))

    @property
    def samples_taken(self) -> int:
        return self._count

    def step(self, wrench_sensor, dt: float) -> None:
        """Advance the sensor's clock by dt [s] with the true wrench (6,) [N, N m] (sensor frame; an array or six
        floats) held over it."""
        schedule = self._schedules.get((self._phase, 1, self._dt_ticks)) if dt == self._dt_s else None
        if schedule is None or self._ns == 0 or not 0 < len(schedule[0]) <= _MAX_BLOCK:
            self.step_block(np.asarray(wrench_sensor, dtype=float).reshape(1, 6), dt)
            return
        # step_block's common case (a known schedule, one block of samples) without the block's bookkeeping
        rows, self._phase = schedule
        k = len(rows)
        noise = self._noise_rows(k)
        self._count += k
        np.add(noise, wrench_sensor, out=self._inputs(k))
        self._filter(k)

    def step_block(self, wrenches_sensor: np.ndarray, dt: float) -> None:
        """Advance S sub-steps of dt [s] at once: row s of wrenches_sensor (S, 6) [N, N m] (sensor frame) is the
        true wrench held over sub-step s. The same samples as S calls of `step`, computed together.

        The K samples that fall in the block are filtered in one product: with the filter's sample map
        z+ = A z + B u (filter_matrix), z_K = A^K z_0 + sum_j A^(K-1-j) B u_j, whose matrix [A^K, A^(K-1) B, ...,
        B] is built once per K. Small allocations only (the gathered rows, the product), and a noise block
        drawn every 2048 samples.
        """
        if dt != self._dt_s:
            dt_ns = round(dt * 1e9)
            if not dt_ns > 0:
                raise ValueError(f"JR3 step dt = {dt!r} s: must be > 0 (at least 1 ns)")
            self._dt_s = dt
            self._dt_ticks = dt_ns * self._rate
        n_sub = len(wrenches_sensor)
        key = (self._phase, n_sub, self._dt_ticks)
        schedule = self._schedules.get(key)
        if schedule is None:
            schedule = self._schedule(n_sub)
            if len(self._schedules) < _MAX_SCHEDULES:
                self._schedules[key] = schedule
        rows, self._phase = schedule
        k = len(rows)
        if k == 0:
            return
        noise = self._noise_rows(k)
        self._count += k
        ns = self._ns
        if ns == 0:
            self._y = wrenches_sensor[rows[-1]] + noise[-1]
            return
        single = n_sub == 1  # one wrench held over the whole step: no gather needed
        if k <= _MAX_BLOCK:  # a control step's samples: one block
            u = self._inputs(k)  # (K, 6) view of the input buffer
            np.add(noise, wrenches_sensor[0] if single else wrenches_sensor[rows], out=u)
            self._filter(k)
            return
        for start in range(0, k, _MAX_BLOCK):  # long steps (tests, start-up) in blocks of bounded size
            block = noise[start:start + _MAX_BLOCK]
            u = self._inputs(len(block))
            if single:
                np.add(block, wrenches_sensor[0], out=u)
            else:  # each sample takes the wrench of the sub-step containing its instant
                np.add(block, wrenches_sensor[rows[start:start + _MAX_BLOCK]], out=u)
            self._filter(len(block))

    def _inputs(self, k: int) -> np.ndarray:
        """The (k, 6) view of the input buffer where a block's samples u_0 .. u_(k-1) go (kept per k)."""
        view = self._input_views.get(k)
        if view is None:
            ns = self._ns
            view = self._input_views[k] = self._x[ns + 6:ns + 6 + 6 * k].reshape(k, 6)
        return view

    def _filter(self, k: int) -> None:
        """The filter over the k samples in the input buffer, k <= _MAX_BLOCK.

        The buffer is [z_0; u_prev; u_0 .. u_(K-1)]: the input over each sample interval is the sample at its
        start, so z_K = [A^K, A^(K-1) B, .., B] [z_0; u_prev; u_0 .. u_(K-2)], and u_(K-1) is the next u_prev."""
        views = self._block_views.get(k)
        if views is None:
            ns, x = self._ns, self._x
            views = self._block_views[k] = (self._block_matrix(k), x[:ns + 6 * k], x[:ns], x[ns:ns + 6],
                                            x[ns + 6 * k:ns + 6 * k + 6])
        g, inputs, z, u_prev, u_last = views
        g.dot(inputs, out=self._z_next)
        z[:] = self._z_next
        u_prev[:] = u_last

    def _schedule(self, n_sub: int) -> tuple[np.ndarray, int]:
        """(sub-step index of each sample in a block of n_sub sub-steps, the phase after it), from the phase
        accumulator in exact integer arithmetic."""
        phase, rows = self._phase, []
        for s in range(n_sub):
            phase += self._dt_ticks
            while phase >= _NS_PER_S:
                phase -= _NS_PER_S
                rows.append(s)
        return np.array(rows, dtype=np.intp), phase

    def _noise_rows(self, k: int) -> np.ndarray:
        """The next k rows of the noise sequence (bias included), (k, 6), drawing new blocks as needed."""
        i = self._noise_i
        if i + k <= _NOISE_BLOCK:
            self._noise_i = i + k
            return self._noise[i:i + k]
        parts = [self._noise[i:]]
        need = k - (_NOISE_BLOCK - i)
        while True:
            self._noise = self._draw_noise()
            take = min(need, _NOISE_BLOCK)
            parts.append(self._noise[:take])
            need -= take
            if need == 0:
                self._noise_i = take
                return np.concatenate(parts)

    def _block_matrix(self, k: int) -> np.ndarray:
        """[A^k, A^(k-1) B, ..., A B, B] (ns, ns + 6 k) of the filter's sample map z+ = A z + B u."""
        g = self._blocks.get(k)  # at most _MAX_BLOCK of them
        if g is None:
            ns = self._ns
            a, b = self._m[:, :ns], self._m[:, ns:]
            columns = [b]
            for _ in range(k - 1):
                columns.append(a @ columns[-1])
            g = np.hstack([np.linalg.matrix_power(a, k)] + columns[::-1])
            self._blocks[k] = g
        return g

    def output(self) -> np.ndarray:
        """The latest filtered sample before zeroing, saturation and quantisation, (6,) [N, N m] (a copy)."""
        return self._y.copy()

    def zero(self) -> None:
        """ZERO: the latest sample becomes the offset removed from every later reading."""
        self._offset = self._y.copy()

    def read(self) -> Jr3Reading:
        """The latest sample as the sensor reports it: counts, frame counter, error word, decoded wrench."""
        counts, frame_counter, error = self.read_counts()
        wrench = np.zeros(6) if self._count == 0 else jr3_codec.decode(counts, self.lsb)
        return Jr3Reading(counts, frame_counter, error, wrench)

    def read_counts(self) -> tuple[np.ndarray, int, int]:
        """(counts (6,) int16, frame counter, error word) of `read()`, without decoding the wrench (what a board or
        bridge sends)."""
        if self._count == 0:
            return np.zeros(6, dtype=np.int16), 0, jr3_codec.ERROR_SYSTEM_BUSY
        counts, error = jr3_codec.encode(self._y - self._offset, self.lsb)
        return counts, self._count & 0xFFFF, error
