"""Probe ray directions: uniform on the sphere, exact face estimator for uniform radiance, compact groups."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clipgi.trace.directions import (
    cluster_order,
    face_weights,
    fibonacci_sphere,
    random_rotation,
    ray_directions,
)
from clipgi.trace.sky import FACE_AXES


def mean_group_radius(d, group):
    g = d[: len(d) // group * group].reshape(-1, group, 3)
    m = g.mean(axis=1)
    m /= np.linalg.norm(m, axis=1, keepdims=True)
    return float(np.degrees(np.arccos(np.clip(np.einsum("gkc,gc->gk", g, m), -1, 1))).mean())


@pytest.mark.parametrize("n", [64, 256, 1024, 2048])
def test_moments_of_uniform_sphere(n):
    d = ray_directions(n)
    assert d.shape == (n, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    # i.i.d. uniform samples would give std 1/sqrt(3N) for the mean and ~0.3/sqrt(N) for the 2nd moment;
    # a low-discrepancy set must do at least as well, so 1/sqrt(N) bounds both.
    mean = np.abs(d.mean(axis=0)).max()
    second = np.abs(d.T @ d / n - np.eye(3) / 3).max()
    print(f"N={n}: |mean|={mean:.2e} |M2 - I/3|={second:.2e} (bound {1 / math.sqrt(n):.2e})")
    assert mean < 1.0 / math.sqrt(n)
    assert second < 1.0 / math.sqrt(n)


@pytest.mark.parametrize("n, tol", [(1024, 3e-3), (256, 5e-3), (64, 2e-2)])
def test_raw_face_estimator_uniform_radiance(n, tol):
    # E_f = (4 pi / N) sum L max(0, a_f . d) = pi L for uniform L, up to the set's quadrature error
    d = ray_directions(n)
    E = 4 * math.pi / n * np.clip(d @ FACE_AXES.T, 0, None).sum(axis=0)
    rel = np.abs(E / math.pi - 1)
    print(f"N={n}: raw face estimator relative error per face {np.round(rel, 5)}")
    assert rel.max() < tol


def test_face_weights_exact_for_uniform_and_close_to_raw():
    d = ray_directions(1024)
    w = face_weights(d)
    np.testing.assert_allclose(w.sum(axis=0), math.pi, rtol=1e-12)
    raw = 4 * math.pi / 1024 * np.clip(d @ FACE_AXES.T, 0, None)
    np.testing.assert_allclose(w, raw, rtol=3e-3, atol=0)
    # a cosine-lobe radiance L(d) = max(0, d.y): E_+y = integral cos^2 = 2 pi / 3, E_-y = 0
    L = np.clip(d[:, 1], 0, None)
    E = w.T @ L
    assert abs(E[2] - 2 * math.pi / 3) < 3e-3 * 2 * math.pi / 3
    assert E[3] == 0.0


def test_groups_are_compact():
    d = ray_directions(1024, 64)
    clustered = mean_group_radius(d, 64)
    rng = np.random.default_rng(0)
    shuffled = mean_group_radius(d[rng.permutation(1024)], 64)
    # 16 groups of 64: each covers ~4 pi / 16 sr, a cap of angular radius acos(7/8) = 29 deg, mean
    # angle to its centre ~2/3 of that; random groups are spread over the sphere (~90 deg).
    print(f"mean angular radius of a group: clustered {clustered:.1f} deg, random {shuffled:.1f} deg")
    assert clustered < 25.0
    assert shuffled > 70.0
    # the ordering is a permutation of the Fibonacci set
    f = fibonacci_sphere(1024)
    assert np.allclose(np.sort(f, axis=0), np.sort(d, axis=0))


def test_cluster_order_is_a_balanced_permutation():
    d = fibonacci_sphere(1000)
    order = cluster_order(d, 64)
    assert sorted(order.tolist()) == list(range(1000))


def test_directions_are_fixed_and_read_only():
    a, b = ray_directions(256), ray_directions(256)
    assert a is b
    with pytest.raises(ValueError):
        a[0, 0] = 1.0


def test_random_rotation_is_a_rotation():
    r = random_rotation(np.random.default_rng(3))
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(r) - 1) < 1e-12


@pytest.mark.parametrize("bad", [0, -4, 2.5, "x"])
def test_bad_counts(bad):
    with pytest.raises(ValueError, match="count"):
        ray_directions(bad)


def test_probe_ray_set_is_the_rotated_directions_and_their_face_weights_cached_read_only():
    from clipgi.trace.directions import face_weights, probe_ray_set, random_rotation, ray_directions

    rot = random_rotation(np.random.default_rng(2))
    dirs, fw = probe_ray_set(256, 64, rot)
    want = ray_directions(256, 64) @ rot.T
    np.testing.assert_allclose(dirs, want, atol=1e-15)
    np.testing.assert_allclose(fw, face_weights(want), atol=1e-15)
    again = probe_ray_set(256, 64, rot.copy())
    assert again[0] is dirs and again[1] is fw  # the frame's other queues reuse them
    assert not dirs.flags.writeable and not fw.flags.writeable
    np.testing.assert_array_equal(probe_ray_set(256, 64)[0], ray_directions(256, 64))
    with pytest.raises(ValueError, match="rotation"):
        probe_ray_set(256, 64, 2.0 * rot)
