"""JR3 counts and CAN payloads (teleop.drivers.jr3_codec) and the sensor model (teleop.sim_hw.jr3_model)."""

import math
import struct

import numpy as np
import pytest

from teleop.drivers import jr3_codec as codec
from teleop.errors import ConfigError
from teleop.schema import build
from teleop.sim_hw.jr3_model import Jr3Model, Jr3Params

FS_FORCE_N = (200, 200, 400)
FS_MOMENT_DNM = (200, 150, 120)
LSB = codec.lsb_per_count(FS_FORCE_N, FS_MOMENT_DNM)
FULL_SCALE = LSB * codec.COUNTS_FULL_SCALE


def quiet(**kw) -> Jr3Params:
    kw.setdefault("noise_std", (0.0,) * 6)
    return Jr3Params(full_scale_force_n=FS_FORCE_N, full_scale_moment_dnm=FS_MOMENT_DNM, **kw)


# --- the codec -------------------------------------------------------------------------------------------


def test_one_count_is_full_scale_over_16384_and_moment_full_scales_are_in_tenths_of_newton_metres():
    np.testing.assert_allclose(LSB[:3], np.array(FS_FORCE_N) / 16384)
    np.testing.assert_allclose(LSB[3:], np.array(FS_MOMENT_DNM) / 16384 / 10)
    np.testing.assert_allclose(FULL_SCALE, [200, 200, 400, 20, 15, 12])
    counts = np.array([16384, -16384, 8192, 16384, -8192, 1], dtype=np.int16)
    np.testing.assert_allclose(codec.decode(counts, LSB), [200, -200, 200, 20, -7.5, 12 / 16384])


def test_counts_quantise_to_the_nearest_count():
    k = np.array([0, 1, -1, 123, -4567, 16383])
    for frac in (0.0, 0.3, -0.3, 0.49):
        counts, error = codec.encode((k + frac) * LSB, LSB)
        assert error == 0
        np.testing.assert_array_equal(counts, k)
        assert counts.dtype == np.int16


@pytest.mark.parametrize("axis", range(6))
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_counts_saturate_at_16384_with_that_axis_error_bit(axis, sign):
    w = 0.5 * FULL_SCALE * np.array([1, -1, 1, -1, 1, -1])
    w[axis] = sign * 1.5 * FULL_SCALE[axis]
    counts, error = codec.encode(w, LSB)
    assert counts[axis] == sign * 16384
    assert error == codec.ERROR_SATURATED_AXIS[axis]
    others = [i for i in range(6) if i != axis]
    np.testing.assert_array_equal(np.abs(counts[others]), 8192)


def test_exactly_full_scale_is_not_saturation_and_infinity_is():
    counts, error = codec.encode(FULL_SCALE, LSB)
    assert error == 0 and np.all(counts == 16384)
    counts, error = codec.encode(np.array([np.inf, -np.inf, 0, 0, 0, 0]), LSB)
    assert error == codec.ERROR_SATURATED_AXIS[0] | codec.ERROR_SATURATED_AXIS[1]
    np.testing.assert_array_equal(counts, [16384, -16384, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="axis 2"):
        codec.encode(np.array([0, 0, np.nan, 0, 0, 0]), LSB)


def test_decode_of_encode_is_within_half_a_count_inside_full_scale():
    rng = np.random.default_rng(1)
    for _ in range(200):
        w = rng.uniform(-1, 1, 6) * FULL_SCALE
        counts, error = codec.encode(w, LSB)
        assert error == 0
        assert np.all(np.abs(codec.decode(counts, LSB) - w) <= 0.5 * LSB * (1 + 1e-12))


def test_forces_and_moments_payloads_round_trip_with_the_same_frame_counter():
    rng = np.random.default_rng(2)
    for _ in range(100):
        counts = rng.integers(-16384, 16385, 6).astype(np.int16)
        counter = int(rng.integers(0, 200_000))
        forces, moments = codec.pack_sample(counts, counter)
        assert len(forces) == len(moments) == codec.FRAME_BYTES == 8
        back, back_counter = codec.unpack_sample(forces, moments)
        np.testing.assert_array_equal(back, counts)
        assert back_counter == counter % 65536
        assert codec.unpack_axes(forces) == (*counts[:3].tolist(), counter % 65536)


def test_payload_is_little_endian_int16_counts_then_u16_counter():
    assert codec.pack_axes(1, -1, 0x1234, 0xBEEF) == bytes([0x01, 0x00, 0xFF, 0xFF, 0x34, 0x12, 0xEF, 0xBE])
    assert codec.pack_axes(0, 0, 0, 65536 + 7)[6:] == bytes([7, 0])


def test_a_force_frame_is_used_only_with_the_moment_frame_of_its_sample():
    counts = np.arange(6, dtype=np.int16)
    forces, _ = codec.pack_sample(counts, 10)
    _, moments = codec.pack_sample(counts, 11)
    with pytest.raises(ValueError, match="counters differ"):
        codec.unpack_sample(forces, moments)
    with pytest.raises(struct.error):
        codec.unpack_axes(forces[:7])


def test_ids_full_scale_replies_and_cutoffs_round_trip():
    assert codec.can_id(codec.OP_FORCES, 5) == 0x605 and codec.can_id(codec.OP_MOMENTS, 5) == 0x685
    assert codec.split_can_id(0x685) == (codec.OP_MOMENTS, 5)
    for bad_node in (0, 128):
        with pytest.raises(ValueError, match="node id"):
            codec.can_id(codec.OP_FORCES, bad_node)
    with pytest.raises(ValueError, match="operation"):
        codec.can_id(0x601, 1)
    assert codec.unpack_full_scales(codec.pack_full_scales(codec.STATE_READY, 200, 200, 400)) == (0, 200, 200, 400)
    assert len(codec.pack_full_scales(0, 1, 2, 3)) == 7
    assert codec.unpack_cutoff(codec.pack_cutoff(10.25)) == pytest.approx(10.25)
    assert codec.pack_cutoff(10.25) == (1025).to_bytes(2, "little")
    with pytest.raises(ValueError, match="cut-off"):
        codec.pack_cutoff(700.0)


# --- the sensor model ------------------------------------------------------------------------------------


@pytest.mark.parametrize("plant_dt", [1e-4, 1e-3, 3e-5])
def test_sensor_samples_at_8_khz_whatever_the_plant_step(plant_dt):
    m = Jr3Model(quiet(filter="none"))
    steps = round(0.5 / plant_dt)
    for _ in range(steps):
        m.step(np.zeros(6), plant_dt)
    assert m.samples_taken == 4000
    assert m.read().frame_counter == 4000


def test_frame_counter_wraps_at_16_bits():
    m = Jr3Model(quiet(filter="none"))
    for _ in range(65536 + 3):
        m.step(np.zeros(6), 1.0 / 8000)
    assert m.read().frame_counter == 3


def step_response_samples(params, amplitude, t_step, plant_dt=1e-4, duration=0.01):
    """(t_n - t_k, output) at every sample instant t_n after the first sample t_k that sees the step."""
    m = Jr3Model(params)
    rate = params.sample_rate_hz
    out = []
    for i in range(round(duration / plant_dt)):
        t_end = (i + 1) * plant_dt
        w = amplitude if t_end > t_step + 1e-12 else np.zeros(6)
        before = m.samples_taken
        m.step(w, plant_dt)
        if m.samples_taken > before:
            out.append((m.samples_taken / rate, m.output()))
    first = next(t for t, y in out if t > t_step + 1e-12)
    return [(t - first, y) for t, y in out if t >= first - 1e-12]


def test_first_order_filter_meets_its_analytic_step_response_at_the_sample_instants():
    amplitude = np.array([50.0, -20.0, 100.0, 2.0, -1.0, 0.5])
    fc = 300.0
    samples = step_response_samples(quiet(filter="first_order", cutoff_hz=fc), amplitude, t_step=0.0013)
    assert len(samples) > 50
    for t, y in samples:
        np.testing.assert_allclose(y, amplitude * (1 - math.exp(-2 * math.pi * fc * t)), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("zeta", [0.7071, 0.3, 1.5])
def test_second_order_filter_meets_its_analytic_step_response_at_the_sample_instants(zeta):
    amplitude = np.array([50.0, -20.0, 100.0, 2.0, -1.0, 0.5])
    fc = 400.0
    wn = 2 * math.pi * fc

    def response(t):
        if zeta < 1:
            wd = wn * math.sqrt(1 - zeta**2)
            return 1 - math.exp(-zeta * wn * t) * (math.cos(wd * t) + zeta * wn / wd * math.sin(wd * t))
        s1, s2 = -wn * (zeta - math.sqrt(zeta**2 - 1)), -wn * (zeta + math.sqrt(zeta**2 - 1))
        return 1 + (s2 * math.exp(s1 * t) - s1 * math.exp(s2 * t)) / (s1 - s2)

    params = quiet(filter="second_order", cutoff_hz=fc, damping_ratio=zeta)
    for t, y in step_response_samples(params, amplitude, t_step=0.0021):
        np.testing.assert_allclose(y, amplitude * response(t), rtol=1e-8, atol=1e-9)


def test_unfiltered_sensor_reports_each_sample_quantised_and_saturated():
    m = Jr3Model(quiet(filter="none"))
    w = np.array([10.0, -250.0, 399.0, 1.0, 16.0, -3.0])
    m.step(w, 1e-3)
    reading = m.read()
    expected, _ = codec.encode(w, LSB)
    np.testing.assert_array_equal(reading.counts, expected)
    assert reading.counts[1] == -16384 and reading.counts[4] == 16384
    assert reading.error_word == codec.ERROR_SATURATED_AXIS[1] | codec.ERROR_SATURATED_AXIS[4]
    np.testing.assert_allclose(reading.wrench, codec.decode(expected, LSB))
    assert np.all(np.abs(reading.wrench[[0, 2, 3, 5]] - w[[0, 2, 3, 5]]) <= 0.5 * LSB[[0, 2, 3, 5]])


def test_no_sample_yet_reads_system_busy():
    reading = Jr3Model(quiet()).read()
    assert reading.error_word == codec.ERROR_SYSTEM_BUSY and reading.frame_counter == 0


def collect_noise(params, n):
    m = Jr3Model(params)
    out = np.empty((n, 6))
    for i in range(n):
        m.step(np.zeros(6), 1.0 / params.sample_rate_hz)  # one sample per step
        out[i] = m.output()
    return out


def test_noise_has_the_configured_std_and_repeats_with_the_seed():
    std = np.array([0.5, 1.0, 2.0, 0.05, 0.1, 0.2])
    params = quiet(filter="none", noise_std=tuple(std), seed=7)
    a = collect_noise(params, 20000)
    np.testing.assert_allclose(a.std(axis=0), std, rtol=0.03)
    assert np.all(np.abs(a.mean(axis=0)) < 4 * std / math.sqrt(20000))
    np.testing.assert_array_equal(collect_noise(params, 20000), a)
    assert not np.array_equal(collect_noise(quiet(filter="none", noise_std=tuple(std), seed=8), 20000), a)


def test_first_order_filter_reduces_the_noise_by_its_analytic_factor():
    std = np.full(6, 1.0)
    fc = 200.0
    a = collect_noise(quiet(filter="first_order", cutoff_hz=fc, noise_std=tuple(std), seed=3), 40000)[200:]
    pole = math.exp(-2 * math.pi * fc / 8000)
    np.testing.assert_allclose(a.std(axis=0), std * math.sqrt((1 - pole) / (1 + pole)), rtol=0.05)


def test_zero_removes_the_bias_and_reset_starts_at_rest():
    bias = (3.0, -2.0, 5.0, 0.1, -0.2, 0.3)
    m = Jr3Model(quiet(filter="second_order", cutoff_hz=100.0, bias=bias))
    load = np.array([0.0, 0.0, -20.0, 0.5, 0.0, 0.0])
    m.reset(load)
    for _ in range(10):
        m.step(load, 1e-4)
        np.testing.assert_allclose(m.output(), load + bias, atol=1e-12)  # no start-up transient
    m.zero()
    assert np.all(m.read().counts == 0)
    m.step(load + np.array([0, 0, 10.0, 0, 0, 0]), 1.0)  # long enough to settle
    np.testing.assert_allclose(m.read().wrench, [0, 0, 10.0, 0, 0, 0], atol=LSB.max())


def test_parameters_are_checked_with_the_key_named():
    with pytest.raises(ConfigError, match="cutoff_hz"):
        build(Jr3Params, {"cutoff_hz": 4000.0}, "slave.toml")
    with pytest.raises(ConfigError, match="filter"):
        build(Jr3Params, {"filter": "kalman"}, "slave.toml")
    with pytest.raises(ConfigError, match="full_scale_moment_dnm"):
        Jr3Params(full_scale_moment_dnm=(0, 10, 10))
    assert build(Jr3Params, {"filter": "none", "seed": 3}, "slave.toml").seed == 3


def per_sample_reference(params, wrench_rows, dt, n_blocks):
    """The sensor as a plain per-sample loop: phase accumulator, noise in sequence, z+ = A z + B u_prev."""
    from teleop.sim_hw.jr3_model import filter_matrix

    rate = params.sample_rate_hz
    m = filter_matrix(params.filter, params.cutoff_hz, params.damping_ratio, 1.0 / rate)
    ns = m.shape[0]
    rng = np.random.default_rng(params.seed)
    noise = np.concatenate([rng.standard_normal((2048, 6)) * np.array(params.noise_std) for _ in range(3)])
    z, u_prev, y = np.zeros(ns), np.zeros(6), np.zeros(6)
    phase, ticks, count, outputs = 0, round(dt * 1e9) * rate, 0, []
    for _ in range(n_blocks):
        for row in wrench_rows:
            phase += ticks
            while phase >= 1_000_000_000:
                phase -= 1_000_000_000
                u = row + noise[count]
                count += 1
                if ns:
                    z = m @ np.concatenate((z, u_prev))
                    y = z[:6]
                else:
                    y = u
                u_prev = u
        outputs.append(y.copy())
    return np.array(outputs), count


@pytest.mark.parametrize("kind", ["none", "first_order", "second_order"])
@pytest.mark.parametrize("dt", [1e-4, 3.7e-5, 2e-3])  # 8 samples per 1 ms block, uneven blocks, 16 per row
def test_a_block_of_sub_steps_gives_the_samples_of_a_per_sample_loop(kind, dt):
    params = Jr3Params(filter=kind, cutoff_hz=450.0, damping_ratio=0.4, noise_std=(0.3,) * 6, seed=5)
    rng = np.random.default_rng(1)
    rows = rng.normal(0.0, 20.0, (10, 6))  # a different wrench in every sub-step
    n_blocks = math.ceil(3000 / (len(rows) * dt * 8000))  # ~3000 samples: a noise refill on the way
    expected, count = per_sample_reference(params, rows, dt, n_blocks)
    m = Jr3Model(params)
    got = []
    for _ in range(n_blocks):
        m.step_block(rows, dt)
        got.append(m.output())
    assert m.samples_taken == count > 2048
    np.testing.assert_allclose(np.array(got), expected, rtol=1e-9, atol=1e-9)


def test_one_long_step_is_filtered_in_bounded_blocks_like_many_short_ones():
    params = quiet(filter="second_order", cutoff_hz=200.0)
    w = np.array([10.0, -5.0, 30.0, 0.2, 0.1, -0.3])
    long, short = Jr3Model(params), Jr3Model(params)
    long.step(w, 0.05)  # 400 samples in one call
    for _ in range(500):
        short.step(w, 1e-4)
    assert long.samples_taken == short.samples_taken == 400
    np.testing.assert_allclose(long.output(), short.output(), rtol=1e-10, atol=1e-10)
