"""filterpy's ExtendedKalmanFilter as a base class whose module is imported at the first call into it.

``import filterpy`` pulls in scipy.stats and scipy.linalg (~1 s, its package ``__init__``
imports every filter and statistic it has); the navigation EKF's own steps never call into
filterpy, so a process that builds the filter and only steps it (``cuv-hil replay``: a
sixth of its whole time) need not pay that. :class:`FilterpyEkf` sets filterpy's
attributes as its ``__init__`` does (same values, same order) and hands each of filterpy's
methods and properties to filterpy's own code, imported when first called: what a filterpy
user reads and calls is filterpy's, bit for bit. Unlike a subclass, an instance is not an
``isinstance`` of filterpy's class.
"""

from __future__ import annotations

import math
import sys

import numpy as np


def filterpy_ekf() -> type:
    """filterpy's ``ExtendedKalmanFilter`` (its module imported now, once)."""
    from filterpy.kalman import ExtendedKalmanFilter

    return ExtendedKalmanFilter


def _delegated(name: str):
    def method(self, *args, **kwargs):
        return getattr(filterpy_ekf(), name)(self, *args, **kwargs)

    method.__name__ = method.__qualname__ = name
    method.__doc__ = f"filterpy's ``ExtendedKalmanFilter.{name}``."
    return method


def _delegated_property(name: str) -> property:
    return property(lambda self: getattr(filterpy_ekf(), name).fget(self),
                    doc=f"filterpy's ``ExtendedKalmanFilter.{name}``.")


class FilterpyEkf:
    """filterpy's ``ExtendedKalmanFilter(dim_x, dim_z, dim_u)``: its attributes, its methods (imported at first call)."""

    def __init__(self, dim_x: int, dim_z: int, dim_u: int = 0) -> None:
        # filterpy's __init__, statement for statement (a test compares the two)
        self.dim_x = dim_x
        self.dim_z = dim_z
        self.dim_u = dim_u
        self.x = np.zeros((dim_x, 1))
        self.P = np.eye(dim_x)
        self.B = 0
        self.F = np.eye(dim_x)
        self.R = np.eye(dim_z)
        self.Q = np.eye(dim_x)
        self.y = np.zeros((dim_z, 1))
        self.z = np.array([None] * dim_z).reshape(dim_z, 1)  # filterpy's reshape_z of it, for a 2-D x
        self.K = np.zeros(self.x.shape)
        self.y = np.zeros((dim_z, 1))
        self.S = np.zeros((dim_z, dim_z))
        self.SI = np.zeros((dim_z, dim_z))
        self._I = np.eye(dim_x)
        self._log_likelihood = math.log(sys.float_info.min)
        self._likelihood = sys.float_info.min
        self._mahalanobis = None
        self.x_prior = self.x.copy()
        self.P_prior = self.P.copy()
        self.x_post = self.x.copy()
        self.P_post = self.P.copy()

    predict_update = _delegated("predict_update")
    update = _delegated("update")
    predict_x = _delegated("predict_x")
    predict = _delegated("predict")
    __repr__ = _delegated("__repr__")
    log_likelihood = _delegated_property("log_likelihood")
    likelihood = _delegated_property("likelihood")
    mahalanobis = _delegated_property("mahalanobis")
