"""Shared fixtures: the paper's machine and made-up machines for the oracles."""

from __future__ import annotations

import os

import numpy as np
import pytest

# A cold numba cache (a fresh clone, CI) makes every compiled run say so on stderr (cli/progress.py):
# the tests that compare stderr would see that line only on a cold cache. The tests of the line
# itself turn it back on.
os.environ["LASERPOSE_COMPILE_NOTE"] = "off"

from laserpose.machine import CutSettings, load_machine


@pytest.fixture(scope="session")
def esamo():
    """The built-in preset, the paper's ESAMO-2545 (section 5.1), under the paper's model: swings
    allowed (``[cut] allow_swings``, SPEC 9). The tests of the paper's numbers and of SPEC 3-8's
    exactness use it and the machines made from it."""
    return load_machine("esamo-2545").with_changes(cut=CutSettings(allow_swings=True))


@pytest.fixture(scope="session")
def esamo_strict():
    """The built-in preset as it is: admissible pairs and reconfigurations (SPEC 9)."""
    return load_machine("esamo-2545")


@pytest.fixture(scope="session")
def heavy(esamo):
    """A made-up machine whose kinetic energy outweighs friction: large inertia, small torque.

    Still feasible everywhere: |w| <= F/k_dl = 2 rad/s and M_max - k_E * 2 > 0.
    """
    return esamo.with_changes(inertia_b_kgm2=4.0, inertia_c_kgm2=12.0, torque_b_max_nm=0.3,
                              torque_c_max_nm=0.3, k_e_b_nms=0.01, k_e_c_nms=0.01)


@pytest.fixture(scope="session")
def weak(esamo):
    """A made-up machine with M_max / k_E = 1 rad/s below F / k_dl = 2 rad/s on both axes:
    a segment turning an axis faster than 1 rad/s is infeasible."""
    return esamo.with_changes(torque_b_max_nm=0.8, k_e_b_nms=0.8, torque_c_max_nm=1.8, k_e_c_nms=1.8)


@pytest.fixture
def rng():
    return np.random.default_rng(20130103)
