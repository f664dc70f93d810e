"""Colours and sizes of every figure, HTML and PNG alike."""

from __future__ import annotations

import numpy as np

#: Colours used for each method in every figure (HTML and PNG).
METHOD_COLORS = {"local": "#e8710a", "global": "#1f6fb4"}
#: Legend names of the methods.
METHOD_NAMES = {"local": "local (least |ΔB|+|ΔC| step)", "global": "global (least energy)"}
SWING_COLOR = "#c8102e"
LIMIT_COLOR = "#555555"
AXIS_COLOR = "#7a7a7a"
VIA_COLOR = "#9a9a9a"
#: Contour colours of the 3D view (no blue/orange/red: those mean methods and swings).
CONTOUR_COLORS = ("#2a9d8f", "#6a4c93", "#7cb518", "#264653", "#d4a017", "#8d6e63",
                  "#b5838d", "#00838f", "#9c27b0", "#558b2f", "#5d4037", "#607d8b")

#: Type of the arrays drawn where 7 significant digits are plenty (angles, speeds, point energies).
F32 = np.float32
#: Most points drawn per line series (min/max per bucket above that).
MAX_PLOT_POINTS = 4000
#: Most CL points drawn in the 3D view.
MAX_3D_POINTS = 20000
#: Most tool axes drawn in the 3D view.
MAX_AXES = 60
#: Most swing markers drawn per method.
MAX_SWING_MARKS = 2000
#: Swings up to this many also get a shaded band across all rows.
MAX_SWING_BANDS = 40
#: Most rows in the per-contour table.
MAX_CONTOUR_ROWS = 200
