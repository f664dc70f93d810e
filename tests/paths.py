"""CL paths for the between-the-points tests (SPEC 9): each as (xyz, axis) arrays, mm and unit axes."""

from __future__ import annotations

import math

import numpy as np

from laserpose.core.demo import demo_loop


def _unit(a):
    a = np.asarray(a, float)
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def demo():
    """The demo loop (100 points and the closing repeat)."""
    p = demo_loop()
    return p[:, :3], p[:, 3:]


def trim(n: int = 400):
    """A wavy trim line (like benchmarks/run.py's ``trim``), tilt 10-35 deg, azimuth turning 4 times."""
    s = np.linspace(0.0, 1.0, n)
    xyz = np.column_stack([900.0 + 2700.0 * s, 1250.0 + 350.0 * np.sin(2 * np.pi * 3.0 * s),
                           150.0 + 40.0 * np.sin(2 * np.pi * 7.0 * s)])
    beta = np.radians(22.5 + 12.5 * np.sin(2 * np.pi * 5.0 * s))
    phi = 2 * np.pi * 4.0 * s + 0.3 * np.sin(2 * np.pi * 11.0 * s)
    return xyz, np.column_stack([np.sin(beta) * np.cos(phi), np.sin(beta) * np.sin(phi), np.cos(beta)])


def tilt_in_one_segment():
    """A flat stretch along X at Z = 100 whose tool axis goes from vertical to 19 deg tilt (about Y)
    within one 40 mm segment, with straight vertical and tilted stretches around it."""
    x = np.array([1000.0, 1020.0, 1040.0, 1080.0, 1100.0, 1120.0])
    b = np.radians([0.0, 0.0, 0.0, 19.0, 19.0, 19.0])
    xyz = np.column_stack([x, np.full(6, 1200.0), np.full(6, 100.0)])
    return xyz, np.column_stack([np.sin(b), np.zeros(6), np.cos(b)])


def near_pole(off_deg: float = 0.3):
    """A straight cut whose tool axis sweeps from 10 deg one side to 10 deg the other of the
    vertical, passing ``off_deg`` from it (within one segment: the C axis turns half a turn there)."""
    t = np.radians(np.linspace(10.0, -10.0, 7))
    off = math.radians(off_deg)
    axis = _unit(np.column_stack([np.sin(t), np.full(7, math.sin(off)), np.cos(t)]))
    xyz = np.column_stack([np.linspace(2000.0, 2060.0, 7), np.full(7, 1200.0), np.full(7, 100.0)])
    return xyz, axis
