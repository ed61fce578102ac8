"""The one-state fast paths of CompiledModel (forward_dynamics, state_derivative): the same numbers as
the batched C call, a fresh result each call, the old shapes, the same errors."""
import numpy as np
import pytest

from conftest import random_arm
from flexlink.runtime.model.parameters import parameter_names


@pytest.fixture(scope="module")
def model():
    from flexlink.runtime.backends.compiled import CompiledModel
    rng = np.random.default_rng(5)
    arm = random_arm(rng, (2, 2), gravity=0.0)
    return CompiledModel(arm), rng


def _state(rng, cm):
    q = rng.normal(size=cm.nq) * 0.01
    q[:cm.r] = rng.normal(size=cm.r)
    return q, rng.normal(size=cm.nq), rng.normal(size=cm.r)


def test_single_equals_the_batched_call_bit_for_bit(model):
    """Both run the same C forward dynamics on the same doubles: equal exactly, shape (1, nq)."""
    cm, rng = model
    for _ in range(5):
        q, qd, tau = _state(rng, cm)
        one = cm.forward_dynamics(q, qd, tau)
        batch = cm.forward_dynamics(q[None], qd[None], tau[None])  # (1, nq) rows: the batched path
        assert one.shape == (1, cm.nq) and np.array_equal(one, batch)
        xd = cm.state_derivative(np.concatenate([q, qd]), tau)
        assert xd.shape == (2 * cm.nq,)
        assert np.array_equal(xd[:cm.nq], qd) and np.array_equal(xd[cm.nq:], batch[0])


def test_single_results_are_fresh_arrays(model):
    """No shared mutable result: a later call does not change an earlier answer."""
    cm, rng = model
    q, qd, tau = _state(rng, cm)
    a = cm.forward_dynamics(q, qd, tau)
    keep = a.copy()
    x = cm.state_derivative(np.concatenate([q, qd]), tau)
    keep_x = x.copy()
    q2, qd2, tau2 = _state(rng, cm)
    b = cm.forward_dynamics(q2, qd2, tau2)
    cm.state_derivative(np.concatenate([q2, qd2]), tau2)
    assert not np.shares_memory(a, b) and np.array_equal(a, keep) and np.array_equal(x, keep_x)
    assert not np.array_equal(a, b)


def test_single_converts_and_broadcasts_like_before(model):
    """float32 / int states are converted, a scalar torque is applied to every joint, a list state
    takes the batched path; all agree with the float64 call."""
    cm, rng = model
    q, qd, tau = _state(rng, cm)
    q32, qd32 = q.astype(np.float32), qd.astype(np.float32)
    ref = cm.forward_dynamics(q32.astype(float), qd32.astype(float), tau)
    assert np.array_equal(cm.forward_dynamics(q32, qd32, tau), ref)
    assert np.array_equal(cm.forward_dynamics(q, qd, 0.5), cm.forward_dynamics(q, qd, np.full(cm.r, 0.5)))
    assert np.array_equal(cm.forward_dynamics(list(q), list(qd), list(tau)), cm.forward_dynamics(q, qd, tau))
    with pytest.raises(ValueError):
        cm.forward_dynamics(q, qd, np.ones(cm.r + 1))
    with pytest.raises(ValueError):
        cm.state_derivative(np.ones(2 * cm.nq + 1), tau)


def test_single_follows_a_replaced_parameter_vector_and_refuses_an_indefinite_mass_matrix(model):
    """Replacing ``cm.p`` re-points the cached pointer (the answer equals the batched call with that
    ``p``), and an indefinite M (negative link-2 inertia) raises SimulationError on both single calls."""
    from flexlink.runtime.backends.compiled import SimulationError
    cm, rng = model
    q, qd, tau = _state(rng, cm)
    old = cm.p
    scaled = cm.p.copy()
    names = parameter_names(cm.arm.modes)
    scaled[names.index("m2")] *= 1.5
    bad = cm.p.copy()
    for k in ("m2", "S2", "I2"):
        bad[names.index(k)] *= -50.0
    try:
        cm.forward_dynamics(q, qd, tau)  # pointers made for the old p
        cm.p = scaled
        got = cm.forward_dynamics(q, qd, tau)
        assert np.array_equal(got, cm.forward_dynamics(q[None], qd[None], tau[None], scaled))
        assert not np.array_equal(got, cm.forward_dynamics(q[None], qd[None], tau[None], old))
        cm.p = bad
        with pytest.raises(SimulationError, match="not positive definite"):
            cm.forward_dynamics(q, qd, tau)
        with pytest.raises(SimulationError, match="not positive definite"):
            cm.state_derivative(np.concatenate([q, qd]), tau)
    finally:
        cm.p = old


def test_two_threads_sharing_one_model_get_their_own_answers(model):
    """The C call runs without the GIL; with buffers shared between threads another thread's inputs
    overwrote them mid-call (found in review: about 19 wrong results in 20000 calls per thread)."""
    import threading
    cm, rng = model
    states = [np.concatenate(_state(rng, cm)[:2]) for _ in range(2)]
    u = rng.normal(size=cm.r)
    want = [cm.state_derivative(x, u) for x in states]
    wrong = [0, 0]

    def work(k):
        for _ in range(20000):
            if not np.array_equal(cm.state_derivative(states[k], u), want[k]):
                wrong[k] += 1

    threads = [threading.Thread(target=work, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert wrong == [0, 0]


@pytest.mark.parametrize("call", [
    lambda cm: cm.state_derivative(np.zeros(1), np.zeros(cm.r)),       # x of length 1 would broadcast
    lambda cm: cm.state_derivative(np.zeros(2 * cm.nq), np.zeros(1)),  # tau of length 1 with r = 2
    lambda cm: cm.forward_dynamics(np.zeros(cm.nq), np.zeros(cm.nq), np.zeros(1)),
    lambda cm: cm.state_derivative([0.0] * (2 * cm.nq + 1), 0.0),
])
def test_single_calls_refuse_wrong_lengths(model, call):
    cm, _ = model
    with pytest.raises(ValueError):
        call(cm)
