"""The station's design container: the feedback law it evaluates."""

import numpy as np
import pytest

from rolling_drake.control.planar_design import DesignError, PlanarControllerDesign


def _design():
    t = np.array([0.0, 1.0])
    x = np.zeros((2, 10))
    x[1, 3] = np.pi  # s_o from 0 to pi
    u = np.array([[0.0, 1.0, 0.0], [0.0, 3.0, 0.0]])
    K = np.zeros((2, 3, 10))
    K[:, 1, 3] = [2.0, 4.0]
    return PlanarControllerDesign("test", t, x, u, K, x[1], np.zeros(3), np.eye(3, 10))


def test_the_law_interpolates_the_nominal_and_wraps_angle_errors():
    d = _design()
    x = np.zeros(10)
    x[3] = 0.5 * np.pi + 0.1  # 0.1 ahead of the nominal at t = 0.5
    # u = u_nom - K e = (0, 2, 0) - (0, 3 * 0.1, 0)
    np.testing.assert_allclose(d.command(0.5, x), [0.0, 2.0 - 0.3, 0.0], atol=1e-12)
    x[3] = 0.5 * np.pi + 0.1 + 2 * np.pi  # a full turn more: the same error
    np.testing.assert_allclose(d.command(0.5, x), [0.0, 1.7, 0.0], atol=1e-12)
    x_final = d.x_final.copy()
    x_final[0] = 0.2  # after the nominal: the final LQR about x_final
    np.testing.assert_allclose(d.command(1.5, x_final), [-0.2, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(d.open_loop_command(0.25), [0.0, 1.5, 0.0])


def test_malformed_designs_are_named():
    d = _design()
    with pytest.raises(DesignError, match="design.gains"):
        PlanarControllerDesign("x", d.t, d.x_nominal, d.u_nominal, d.gains * np.nan,
                               d.x_final, d.u_final, d.gain_final)  # fmt: skip
    with pytest.raises(DesignError, match="design.t"):
        PlanarControllerDesign("x", d.t[::-1], d.x_nominal, d.u_nominal, d.gains,
                               d.x_final, d.u_final, d.gain_final)  # fmt: skip
