"""The cores' joint velocity estimate: the exact first-order low-pass of the backward difference, over the real
interval of a late sample."""

import math

import numpy as np
import pytest

from teleop.controllers.velocity_estimate import VelocityEstimator, filtered_velocity, velocity_filter_coefficient
from teleop.drivers.encoder_codec import EncoderCodec, MultiTurnDecoder


def test_the_velocity_filter_is_the_exact_first_order_lowpass_of_the_difference():
    period, cutoff = 1e-3, 200.0
    alpha = velocity_filter_coefficient(cutoff, period)
    assert alpha == pytest.approx(math.exp(-2 * math.pi * cutoff * period))
    # a ramp q = v t from rest: the difference is v every sample, the estimate rises as v (1 - alpha^k)
    v_true = np.array([0.7, -1.3])
    est = VelocityEstimator(np.zeros(2), period, cutoff)
    for k in range(1, 30):
        v = est.update(v_true * k * period)
        np.testing.assert_allclose(v, v_true * (1 - alpha**k), rtol=1e-12)
    # the pure function is the same law
    np.testing.assert_allclose(
        filtered_velocity(np.array([1.0]), np.array([0.003]), np.array([0.001]), period, alpha),
        alpha * 1.0 + (1 - alpha) * 2.0,
    )


def test_the_velocity_of_quantised_angles_stays_within_the_count_noise():
    codec = EncoderCodec([4096.0 * 160])
    period = 1e-3
    decoder = MultiTurnDecoder(codec, codec.encode(np.zeros(1)))
    est = VelocityEstimator(np.zeros(1), period)
    v_true, errors = 0.0123, []  # 1.28 counts per sample: the raw difference is one count or two
    for k in range(1, 2000):
        v = est.update(decoder.update(codec.encode(np.array([v_true * k * period]))))
        if k > 100:
            errors.append(v[0] - v_true)
    one_count_per_sample = codec.resolution_rad[0] / period
    assert abs(np.mean(errors)) < 0.01 * v_true
    assert np.max(np.abs(errors)) < one_count_per_sample


def test_velocity_filter_parameters_are_checked():
    with pytest.raises(ValueError, match="cutoff_hz"):
        velocity_filter_coefficient(0.0, 1e-3)
    with pytest.raises(ValueError, match="period_s"):
        velocity_filter_coefficient(100.0, -1e-3)


def test_a_late_sample_is_differenced_over_its_real_interval():
    period, cutoff = 1e-3, 50.0
    v_true = np.array([0.4])
    est = VelocityEstimator(np.zeros(1), period, cutoff, t0_ns=0)
    on_time = VelocityEstimator(np.zeros(1), period, cutoff, t0_ns=0)
    # on time, update_at is update
    for k in range(1, 5):
        np.testing.assert_array_equal(est.update_at(v_true * k * period, k * 1_000_000), on_time.update(v_true * k * period))
    # three periods late: the difference over 3 ms is still the true velocity, through the filter of a 3 ms step
    v = est.update_at(v_true * 7 * period, 7_000_000)
    alpha3 = math.exp(-2 * math.pi * cutoff * 3e-3)
    np.testing.assert_allclose(v, alpha3 * on_time.v + (1 - alpha3) * v_true, rtol=1e-12)
    # the same time again (no new sample) keeps the estimate
    np.testing.assert_array_equal(est.update_at(v_true * 9 * period, 7_000_000), v)
