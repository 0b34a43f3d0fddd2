"""The coherent-stack bound's helpers (benchmarks/eval_coherent_bound.py, issue 14): the stack's SNR is in noise
sigmas for both sums, a coherent echo gains over the envelope, and the roughness field has the asked rms."""
import numpy as np

from benchmarks.eval_coherent_bound import at, rough_phase, stack_snr


def test_noise_alone_stacks_to_about_zero_sigma_and_an_echo_coherently_above_its_envelope():
    rng = np.random.default_rng(0)
    power, n = 4.0, 400
    coherent, envelope = zip(*(stack_snr(np.sqrt(power / 2) * (rng.standard_normal(n) + 1j * rng.standard_normal(n)),
                                         power) for _ in range(300)))
    assert abs(np.mean(coherent)) < 0.2 and abs(np.mean(envelope)) < 0.2
    assert 0.8 < np.std(envelope) < 1.2 and 0.8 < np.std(coherent) < 1.2
    echo = 0.5 * np.sqrt(power) + np.sqrt(power / 2) * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
    c, e = stack_snr(echo, power)                   # half a sigma per ping, in phase
    assert c > 6 and c > 2 * e
    assert stack_snr(np.array([], complex), power) == (-np.inf, -np.inf)


def test_the_roughness_field_has_its_rms_and_none_is_zero():
    along = np.arange(4000) * 0.005
    phase = rough_phase(along, 1.5, 0.03, np.random.default_rng(1))
    assert np.isclose(phase.std(), 1.5) and np.corrcoef(phase[:-1], phase[1:])[0, 1] > 0.9
    assert not rough_phase(along, 0.0, 0.03, np.random.default_rng(1)).any()


def test_reading_at_a_fractional_sample_is_linear():
    z = np.array([[0.0, 2.0, 4.0], [1.0, 1.0, 3.0]], complex)
    np.testing.assert_allclose(at(z, np.array([0, 1]), np.array([0.25, 1.5])), [0.5, 2.0])
