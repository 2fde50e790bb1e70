"""FilterpyEkf: filterpy's EKF attributes and methods without importing filterpy until one is called."""

import subprocess
import sys

import numpy as np
import pytest


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return type(a) is type(b) and a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b)
    return a == b and type(a) is type(b)


@pytest.mark.parametrize("dims", [(6, 4, 0), (6, 1, 0), (3, 2, 1)])
def test_init_sets_filterpys_attributes_with_the_same_values(dims):
    from filterpy.kalman import ExtendedKalmanFilter

    from cuv_hil.autopilot.filterpy_base import FilterpyEkf

    ours, theirs = FilterpyEkf(*dims), ExtendedKalmanFilter(*dims)
    assert list(vars(ours)) == list(vars(theirs))
    for name, value in vars(theirs).items():
        assert _same(getattr(ours, name), value), name


def test_methods_are_filterpys_own_results():
    from filterpy.kalman import ExtendedKalmanFilter

    from cuv_hil.autopilot.filterpy_base import FilterpyEkf

    rng = np.random.default_rng(7)
    ours, theirs = FilterpyEkf(3, 2), ExtendedKalmanFilter(3, 2)
    for f in (ours, theirs):
        f.F = np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.1], [0.0, 0.0, 1.0]])
        f.Q = np.eye(3) * 0.01
    H = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    for _ in range(5):
        z = rng.normal(size=(2, 1))
        for f in (ours, theirs):
            f.predict_update(z, lambda x: H, lambda x: H @ x)
            f.predict()
            f.update(z, lambda x: H, lambda x: H @ x)
        assert np.array_equal(ours.x, theirs.x) and np.array_equal(ours.P, theirs.P)
        assert ours.log_likelihood == theirs.log_likelihood
        assert ours.likelihood == theirs.likelihood
        assert ours.mahalanobis == theirs.mahalanobis
    assert repr(ours) == repr(theirs)


def test_building_and_stepping_the_navigation_ekf_does_not_import_filterpy():
    code = (
        "import sys\n"
        "from cuv_hil.system import load_run_config\n"
        "from cuv_hil.autopilot.ekf import SurgeYawEkf\n"
        "f = SurgeYawEkf(load_run_config().autopilot.navigation.ekf)\n"
        "f.propagate(0.004); f.update_scalar(0, 0.1, 0.01)\n"
        "print('filterpy' in sys.modules, 'scipy.stats' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.split() == ["False", "False"]
