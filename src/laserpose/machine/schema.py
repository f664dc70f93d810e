"""Machine model: the TOML schema of SPEC section 5 and the built-in presets.

A :class:`Machine` holds the numbers in the units of the file (mm, degrees,
mm/min) and offers the SI values the energy model uses (m, rad, m/s).
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources

from laserpose.errors import InputError

#: Built-in presets: the TOML files of ``machine/presets`` by name.
PRESETS = tuple(sorted(f.name[:-5] for f in resources.files("laserpose.machine").joinpath("presets").iterdir()
                      if f.name.endswith(".toml")))
DIALECTS = ("linuxcnc", "iso", "sinumerik")
#: How ``verify`` may read a program's dwell words: as it shows (``auto``) or as one dialect.
READ_DIALECTS = ("auto", *DIALECTS)
OUTPUTS = ("joint", "tcp")

#: LinuxCNC planner models (SPEC 11); the modules live in ``laserpose.nc.planner``.
PLANNERS = ("linuxcnc-2.9",)

_INF = math.inf
MAX_C_SPAN_DEG = 7200.0
#: Largest magnitude of any number in a machine file, in the key's unit (as for CL coordinates):
#: beyond it squares and sums in the model overflow, and no machine has such a value.
MAX_MAGNITUDE = 1e9


@dataclass(frozen=True)
class Key:
    """One key of the machine file (SPEC 5, 8, 9, 10), declared once: its checks, its default, where
    its value goes and what it means.

    Attributes
    ----------
    name : str
        ``table.key`` (``name`` at the top level).
    kind : str
        ``str``, ``num`` (a float; TOML integers too), ``int``, ``bool``, ``range`` ([min, max]),
        ``vec3``, ``vec5``.
    unit : str
        The value's unit, "" for none.
    doc : str
        What it is.
    check : str
        A rule of the kind: ``>0``, ``>=0``, ``dir`` (1 or -1), ``head-bc``, ``dialect``, ``output``,
        ``line`` (one line), ``b`` (B limits inside (-180, 180)), ``c`` (a C span of at most
        :data:`MAX_C_SPAN_DEG`).
    required : bool
        Whether a machine file must give it.
    default : object
        The value where the file leaves it out (``default_doc`` words one that depends on another
        key).
    upper : float or None
        Largest magnitude, in the key's unit (None: :data:`MAX_MAGNITUDE`), and ``why``
        (docs/choices.md).
    attr : str
        Where the value goes: a :class:`Machine` field, ``nc.<field>`` (:class:`NCSettings`) or
        ``cut.<field>`` (:class:`CutSettings`); "" for nowhere (``kinematics.type``).
    """

    name: str
    kind: str
    unit: str
    doc: str
    check: str = ""
    required: bool = False
    default: object = None
    default_doc: str = ""
    upper: float | None = None
    why: str = ""
    attr: str = ""


_HEAD = "a head offset of more than 10 m"
_FEED = "a feed of more than 1e6 mm/min (16.7 m/s)"
_FREE = (-_INF, _INF)

#: Every key of the machine file, in the order of SPEC 5 and 8-10.
KEYS: tuple[Key, ...] = (
    Key("name", "str", "", "the machine's name", default_doc="the file's name without its extension",
        attr="name"),
    Key("kinematics.type", "str", "", "the kinematics: only a head-head B/C machine", check="head-bc",
        required=True),
    Key("kinematics.l1_mm", "num", "mm", "L1, from the pivot along the B head (SPEC 2)", required=True, upper=1e4,
        why=_HEAD, attr="l1_mm"),
    Key("kinematics.l2_mm", "num", "mm", "L2, from the B axis to the tool tip (SPEC 2)", required=True, upper=1e4,
        why=_HEAD, attr="l2_mm"),
    Key("kinematics.singular_tol_deg", "num", "deg", "a tool axis within this of +Z is vertical (C free)",
        check=">=0", default=0.001, upper=1.0,
        why="a tool axis tilted by more than 1 degree is no vertical axis: its C matters", attr="singular_tol_deg"),
    Key("kinematics.b_direction", "int", "", "NC value of B = direction x model angle (SPEC 9)", check="dir",
        default=1, attr="b_direction"),
    Key("kinematics.c_direction", "int", "", "NC value of C = direction x model angle (SPEC 9)", check="dir",
        default=1, attr="c_direction"),
    Key("limits.x_mm", "range", "mm", "X travel, inclusive", default=_FREE, default_doc="no limit", attr="x_mm"),
    Key("limits.y_mm", "range", "mm", "Y travel, inclusive", default=_FREE, default_doc="no limit", attr="y_mm"),
    Key("limits.z_mm", "range", "mm", "Z travel, inclusive", default=_FREE, default_doc="no limit", attr="z_mm"),
    Key("limits.b_deg", "range", "deg", "B limits (NC values), inside (-180, 180)", check="b", required=True,
        attr="b_deg"),
    Key("limits.c_deg", "range", "deg", "C limits (NC values)", check="c", required=True, attr="c_deg"),
    Key("dynamics.feed_mm_min", "num", "mm/min", "F, the cutting feed", check=">0", required=True, upper=1e6,
        why=_FEED, attr="feed_mm_min"),
    Key("dynamics.rapid_mm_min", "num", "mm/min", "the rapid feed", check=">0", default_doc="feed_mm_min",
        upper=1e6, why=_FEED, attr="rapid_mm_min"),
    Key("dynamics.k_dl_mm_per_rad", "num", "mm/rad", "k_dl of eq 12", check=">0", required=True, upper=1e5,
        why="more than 100 m of path per radian", attr="k_dl_mm_per_rad"),
    Key("dynamics.mass_b_kg", "num", "kg", "m_B (reported, not used by the energy model)", check=">=0",
        upper=1e6, why="more than 1000 t", attr="mass_b_kg"),
    Key("dynamics.mass_c_kg", "num", "kg", "m_C (likewise)", check=">=0", upper=1e6, why="more than 1000 t",
        attr="mass_c_kg"),
    Key("dynamics.inertia_b_kgm2", "num", "kg m^2", "J_B", check=">0", required=True, upper=1e6,
        why="more than 1e6 kg m^2", attr="inertia_b_kgm2"),
    Key("dynamics.inertia_c_kgm2", "num", "kg m^2", "J_C + J_B^C", check=">0", required=True, upper=1e6,
        why="more than 1e6 kg m^2", attr="inertia_c_kgm2"),
    Key("dynamics.torque_b_max_nm", "num", "N m", "M_Bmax", check=">0", required=True, upper=1e6,
        why="more than 1e6 N m", attr="torque_b_max_nm"),
    Key("dynamics.torque_c_max_nm", "num", "N m", "M_Cmax", check=">0", required=True, upper=1e6,
        why="more than 1e6 N m", attr="torque_c_max_nm"),
    Key("dynamics.k_e_b_nms", "num", "N m s/rad", "k_E,B", check=">0", required=True, upper=1e6,
        why="more than 1e6 N m s/rad", attr="k_e_b_nms"),
    Key("dynamics.k_e_c_nms", "num", "N m s/rad", "k_E,C", check=">0", required=True, upper=1e6,
        why="more than 1e6 N m s/rad", attr="k_e_c_nms"),
    Key("nc.dialect", "str", "", "controller dialect (linuxcnc, iso, sinumerik)", check="dialect",
        default="linuxcnc", attr="nc.dialect"),
    Key("nc.laser_on", "str", "", "the M code that switches the laser on", default="M3", attr="nc.laser_on"),
    Key("nc.laser_off", "str", "", "the M code that switches it off", default="M5", attr="nc.laser_off"),
    Key("nc.pierce_dwell_s", "num", "s", "G4 after laser on", check=">=0", default=0.0, upper=60.0,
        why="a pierce dwell of more than a minute; ms for s?", attr="nc.pierce_dwell_s"),
    Key("nc.retract_mm", "num", "mm", "retract and approach along the tool axis at each contour's ends (SPEC 8)",
        check=">=0", default=0.0, upper=1e4, why="a retract of more than 10 m", attr="nc.retract_mm"),
    Key("nc.output", "str", "", "X Y Z words: the pivot (joint) or the tool tip (tcp) (SPEC 9)", check="output",
        default="joint", attr="nc.output"),
    Key("nc.tool", "int", "", "iso: G43.4 H<tool>", check=">=0", default=1, upper=99999,
        why="a tool number of more than 5 digits", attr="nc.tool"),
    Key("nc.tcp_on", "str", "", "the line that switches tool-centre-point control on", check="line",
        default_doc="the dialect's own", attr="nc.tcp_on"),
    Key("nc.tcp_off", "str", "", "the line that switches it off", check="line", default_doc="the dialect's own",
        attr="nc.tcp_off"),
    Key("nc.clearance_mm", "num", "mm", "approach from / retract to, along the tool axis", check=">=0",
        default=10.0, upper=1e4, why="a clearance of more than 10 m", attr="nc.clearance_mm"),
    Key("nc.park", "vec5", "mm, deg", "X Y Z B C words of a last move", default_doc="none", attr="nc.park"),
    Key("cut.tip_tol_mm", "num", "mm", "tip tolerance between the CL points (SPEC 9)", check=">0", default=0.01,
        upper=1.0, why="a tip more than 1 mm off the cut is no cut", attr="cut.tip_tol_mm"),
    Key("cut.axis_tol_deg", "num", "deg", "tool-axis tolerance between the CL points (SPEC 9)", check=">0",
        default=0.05, upper=1.0, why="a beam more than 1 degree off its axis", attr="cut.axis_tol_deg"),
    Key("cut.allow_swings", "bool", "", "the paper's model: no admissibility, no reconfiguration (SPEC 9)",
        default=False, attr="cut.allow_swings"),
    Key("cut.reconfigure_mm", "num", "mm", "retract of a reconfiguration", check=">0",
        default_doc="[nc] clearance_mm", upper=1e4, why="a retract of more than 10 m", attr="cut.reconfigure_mm"),
    Key("cut.cone_deg", "num", "deg", "the beam's tolerance cone near the pole (SPEC 12); 0: the CL axes",
        check=">=0", default=0.0, upper=5.0,
        why="SPEC 12's cone is at most 5 degrees (a beam tilted further cuts another edge)", attr="cut.cone_deg"),
    Key("work.offset_mm", "vec3", "mm", "where the part frame sits in machine coordinates (SPEC 10)",
        default=(0.0, 0.0, 0.0), attr="work_offset_mm"),
    *(Key(f"axes.{a}_{q}", "num", unit, f"{a.upper()} {what} limit (LinuxCNC's [AXIS_{a.upper()}] {ini}, SPEC 11)",
          check=">0", default_doc=dflt, attr=f"axes.{a}_{q}")
      for a in "xyzbc"
      for q, unit, what, ini, dflt in (
          (("vel_mm_s", "mm/s", "velocity", "MAX_VELOCITY", "1000"),
           ("acc_mm_s2", "mm/s^2", "acceleration", "MAX_ACCELERATION", "20000")) if a in "xyz" else
          (("vel_deg_s", "deg/s", "velocity", "MAX_VELOCITY", "torque_max / k_e"),
           ("acc_deg_s2", "deg/s^2", "acceleration", "MAX_ACCELERATION", "torque_max / inertia")))),
    Key("controller.planner", "str", "", "the planner model of the controller (SPEC 11)", check="planner",
        default="linuxcnc-2.9", attr="controller.planner"),
    Key("controller.period_s", "num", "s", "the servo (and trajectory) period", check=">0", default=0.001,
        upper=0.1, why="a servo period of more than 100 ms", attr="controller.period_s"),
    Key("controller.blend_tol_mm", "num", "mm", "the G64 P the programs are written with", check=">0",
        default_doc="[cut] tip_tol_mm", upper=1.0, why="a blend more than 1 mm off the cut is no cut",
        attr="controller.blend_tol_mm"),
)
#: The keys by name.
KEY = {k.name: k for k in KEYS}


def _default(name: str):
    return KEY[name].default


@dataclass(frozen=True)
class NCSettings:
    """The optional ``[nc]`` table (SPEC section 8)."""

    dialect: str = _default("nc.dialect")
    laser_on: str = _default("nc.laser_on")
    laser_off: str = _default("nc.laser_off")
    pierce_dwell_s: float = _default("nc.pierce_dwell_s")
    retract_mm: float = _default("nc.retract_mm")
    output: str = _default("nc.output")
    tool: int = _default("nc.tool")
    tcp_on: str | None = _default("nc.tcp_on")        # None: the dialect's own wrapper (SPEC 9)
    tcp_off: str | None = _default("nc.tcp_off")
    clearance_mm: float = _default("nc.clearance_mm")
    park: tuple[float, ...] | None = _default("nc.park")


@dataclass(frozen=True)
class CutSettings:
    """The optional ``[cut]`` table (SPEC 9): tolerances of the blocks between the CL points, the
    paper's model (swings allowed) and the retract of a reconfiguration."""

    tip_tol_mm: float = _default("cut.tip_tol_mm")
    axis_tol_deg: float = _default("cut.axis_tol_deg")
    allow_swings: bool = _default("cut.allow_swings")
    reconfigure_mm: float | None = _default("cut.reconfigure_mm")   # None: [nc] clearance_mm
    cone_deg: float = _default("cut.cone_deg")                      # SPEC 12


#: Axis limits that SPEC 11 gives X/Y/Z when ``[axes]`` omits them: mm/s and mm/s^2.
DEFAULT_LINEAR_VEL_MM_S = 1000.0
DEFAULT_LINEAR_ACC_MM_S2 = 20000.0


@dataclass(frozen=True)
class AxisLimits:
    """The optional ``[axes]`` table (SPEC 11): every axis's velocity and acceleration limit.

    X/Y/Z in mm/s and mm/s^2, B/C in deg/s and deg/s^2, as LinuxCNC's ``[AXIS_*] MAX_VELOCITY`` /
    ``MAX_ACCELERATION`` of the program's coordinates. ``None``: SPEC 11's default
    (:meth:`Machine.axis_limits`).
    """

    x_vel_mm_s: float | None = None
    x_acc_mm_s2: float | None = None
    y_vel_mm_s: float | None = None
    y_acc_mm_s2: float | None = None
    z_vel_mm_s: float | None = None
    z_acc_mm_s2: float | None = None
    b_vel_deg_s: float | None = None
    b_acc_deg_s2: float | None = None
    c_vel_deg_s: float | None = None
    c_acc_deg_s2: float | None = None


@dataclass(frozen=True)
class ControllerSettings:
    """The optional ``[controller]`` table (SPEC 11): the planner model, its servo period and the
    ``G64 P`` tolerance the programs are written with (``None``: ``[cut] tip_tol_mm``)."""

    planner: str = _default("controller.planner")
    period_s: float = _default("controller.period_s")
    blend_tol_mm: float | None = _default("controller.blend_tol_mm")


def _model_range(lim, direction):
    lo, hi = lim
    return (lo, hi) if direction == 1 else (-hi, -lo)


@dataclass(frozen=True)
class Machine:
    """A head-head B/C laser cutting machine (SPEC sections 2 and 5).

    Lengths in mm, angles in degrees, feeds in mm/min, as in the machine file;
    the ``*_si`` properties give what the energy model (eq 12-20) uses.
    Travel limits that the file omits are ``(-inf, inf)``.
    """

    name: str
    l1_mm: float
    l2_mm: float
    singular_tol_deg: float
    x_mm: tuple[float, float]
    y_mm: tuple[float, float]
    z_mm: tuple[float, float]
    b_deg: tuple[float, float]
    c_deg: tuple[float, float]
    feed_mm_min: float
    rapid_mm_min: float
    k_dl_mm_per_rad: float
    mass_b_kg: float | None
    mass_c_kg: float | None
    inertia_b_kgm2: float
    inertia_c_kgm2: float
    torque_b_max_nm: float
    torque_c_max_nm: float
    k_e_b_nms: float
    k_e_c_nms: float
    nc: NCSettings = field(default_factory=NCSettings)
    source: str = ""
    work_offset_mm: tuple[float, float, float] = _default("work.offset_mm")
    cut: CutSettings = field(default_factory=CutSettings)
    b_direction: int = _default("kinematics.b_direction")   # NC value = direction x model angle (SPEC 9)
    c_direction: int = _default("kinematics.c_direction")
    axes: AxisLimits = field(default_factory=AxisLimits)
    controller: ControllerSettings = field(default_factory=ControllerSettings)

    def axis_limits(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Velocity and acceleration limit of X, Y, Z, B, C (SPEC 11).

        Returns
        -------
        vel, acc : tuple of 5 floats
            mm/s (deg/s for B, C) and mm/s^2 (deg/s^2). Absent keys: X/Y/Z 1000 mm/s and
            20000 mm/s^2; B and C from the motors, velocity ``M_max / k_E`` (where the friction
            torque of eq 18-20 reaches the motor's) and acceleration ``M_max / J``.
        """
        a = self.axes
        motor_v = (math.degrees(self.torque_b_max_nm / self.k_e_b_nms),
                   math.degrees(self.torque_c_max_nm / self.k_e_c_nms))
        motor_a = (math.degrees(self.torque_b_max_nm / self.inertia_b_kgm2),
                   math.degrees(self.torque_c_max_nm / self.inertia_c_kgm2))
        vel = tuple(DEFAULT_LINEAR_VEL_MM_S if v is None else v for v in (a.x_vel_mm_s, a.y_vel_mm_s, a.z_vel_mm_s))
        acc = tuple(DEFAULT_LINEAR_ACC_MM_S2 if v is None else v for v in (a.x_acc_mm_s2, a.y_acc_mm_s2, a.z_acc_mm_s2))
        vel += tuple(d if v is None else v for v, d in zip((a.b_vel_deg_s, a.c_vel_deg_s), motor_v))
        acc += tuple(d if v is None else v for v, d in zip((a.b_acc_deg_s2, a.c_acc_deg_s2), motor_a))
        return vel, acc

    @property
    def blend_tol_mm(self) -> float:
        """The ``G64 P`` the programs are written with (SPEC 11): ``[controller] blend_tol_mm``,
        default ``[cut] tip_tol_mm``."""
        t = self.controller.blend_tol_mm
        return self.cut.tip_tol_mm if t is None else t

    @property
    def part_limits(self) -> tuple[tuple[float, float], ...]:
        """X/Y/Z travel in the part frame: every limit is checked at part + work offset (SPEC 10)."""
        return tuple((lo - o, hi - o) for (lo, hi), o in zip((self.x_mm, self.y_mm, self.z_mm),
                                                               self.work_offset_mm))

    @property
    def model_b_deg(self) -> tuple[float, float]:
        """B limits as model angles (SPEC 9: the file's limits are NC values, direction x model)."""
        return _model_range(self.b_deg, self.b_direction)

    @property
    def model_c_deg(self) -> tuple[float, float]:
        """C limits as model angles."""
        return _model_range(self.c_deg, self.c_direction)

    @property
    def reconfigure_mm(self) -> float:
        """Retract of a reconfiguration (SPEC 9): ``[cut] reconfigure_mm``, default
        ``[nc] clearance_mm`` (default 10 mm)."""
        if self.cut.reconfigure_mm is not None:
            return self.cut.reconfigure_mm
        return self.nc.clearance_mm if self.nc.clearance_mm > 0 else 10.0

    @property
    def feed_si(self) -> float:
        """Feed F in m/s."""
        return self.feed_mm_min / 60000.0

    @property
    def rapid_si(self) -> float:
        """Rapid feed in m/s."""
        return self.rapid_mm_min / 60000.0

    @property
    def k_dl_si(self) -> float:
        """k_dl in m/rad (eq 12)."""
        return self.k_dl_mm_per_rad / 1000.0

    def dynamics_vector(self) -> tuple[float, ...]:
        """``(k_dl, J_B, J_Cz, M_Bmax, M_Cmax, k_EB, k_EC)`` in SI, the energy parameters."""
        return (self.k_dl_si, self.inertia_b_kgm2, self.inertia_c_kgm2, self.torque_b_max_nm,
                self.torque_c_max_nm, self.k_e_b_nms, self.k_e_c_nms)

    def with_changes(self, **changes) -> "Machine":
        """A copy with some fields replaced (tests and what-if studies)."""
        from dataclasses import replace
        return replace(self, **changes)

    def as_table(self) -> list[tuple[str, str]]:
        """(parameter, value with unit) rows for reports."""
        def lim(v, unit):
            lo, hi = v
            if math.isinf(lo) and math.isinf(hi):
                return "no limit"
            return f"[{lo:g}, {hi:g}] {unit}"
        rows = [("name", self.name), ("L1", f"{self.l1_mm:g} mm"), ("L2", f"{self.l2_mm:g} mm"),
                ("X", lim(self.x_mm, "mm")), ("Y", lim(self.y_mm, "mm")), ("Z", lim(self.z_mm, "mm")),
                ("B", lim(self.b_deg, "deg")), ("C", lim(self.c_deg, "deg")),
                ("feed F", f"{self.feed_mm_min:g} mm/min"), ("rapid feed", f"{self.rapid_mm_min:g} mm/min"),
                ("k_dl", f"{self.k_dl_mm_per_rad:g} mm/rad"),
                ("J_B", f"{self.inertia_b_kgm2:g} kg m^2"), ("J_C + J_B^C", f"{self.inertia_c_kgm2:g} kg m^2"),
                ("M_Bmax", f"{self.torque_b_max_nm:g} N m"), ("M_Cmax", f"{self.torque_c_max_nm:g} N m"),
                ("k_E,B", f"{self.k_e_b_nms:g} N m s/rad"), ("k_E,C", f"{self.k_e_c_nms:g} N m s/rad"),
                ("singular tolerance", f"{self.singular_tol_deg:g} deg")]
        if self.mass_b_kg is not None:
            rows.append(("m_B", f"{self.mass_b_kg:g} kg"))
        if self.mass_c_kg is not None:
            rows.append(("m_C", f"{self.mass_c_kg:g} kg"))
        return rows


# table -> key -> (kind, check, required), from KEYS ("" is the top level).
_SCHEMA: dict[str, dict[str, tuple[str, str, bool]]] = {}
for _k in KEYS:
    _table, _, _name = _k.name.rpartition(".")
    _SCHEMA.setdefault(_table, {})[_name] = (_k.kind, _k.check, _k.required)
_SCHEMA.setdefault("", {})
_OPTIONAL_TABLES = {"nc", "cut"}

#: Tighter upper bounds than :data:`MAX_MAGNITUDE`, in the key's unit, and why (docs/choices.md), from
#: KEYS. The retract is also bounded by the X/Y/Z travel (:func:`parse_machine`).
UPPER_BOUNDS = {k.name: (k.upper, k.why) for k in KEYS if k.upper is not None}
#: One M code: the laser is switched by it alone (``M3``, ``M03``, ``m7``).
_M_CODE = re.compile(r"[Mm]\d{1,5}")
#: M codes that no machine-file line may be (the laser's, a tool-centre point switch): what each
#: does to a program (issue 23: ``laser_on = "M2"`` ended the program at the first cut,
#: ``laser_off = "M99"`` loops it on Fanuc).
RESERVED_M = {0: "stops the program", 1: "an optional stop", 2: "ends the program",
              30: "ends the program", 60: "a pallet-change stop", 47: "repeats the program",
              98: "calls a subprogram", 99: "returns from a subprogram (Fanuc: loops the program)",
              6: "a tool change", 61: "sets the tool number",
              **{k: "a digital or analog output that needs a P/E word" for k in range(62, 69)}}
#: The forms of ``[nc] tcp_on`` / ``tcp_off``: each a switch of tool-centre point control and
#: nothing else (issue 23: ``tcp_on = "G91"`` was written before every move and passed verify).
#: (pattern, on or off, dialects, what it is); any of them may have a comment of its dialect after it.
TCP_FORMS = (
    (re.compile(r"G0*43\.4(?:[ \t]*H(?:\{tool\}|\d{1,5}))?", re.I), "on", ("iso",), "ISO's G43.4 H<n>"),
    (re.compile(r"G0*49", re.I), "off", ("iso",), "ISO's G49"),
    (re.compile(r"TRAORI(?:\([ \t]*(?:\{tool\}|\d{1,2})[ \t]*\))?"), "on", ("sinumerik",),
     "Sinumerik's TRAORI or TRAORI(<n>)"),
    (re.compile(r"TRAFOOF"), "off", ("sinumerik",), "Sinumerik's TRAFOOF"),
    (re.compile(r"[Mm]\d{1,5}"), "either", DIALECTS, "one M code (such as Heidenhain's M128 / M129)"),
)
_TCP_COMMENT = {"sinumerik": r"(?:[ \t]*;[^\n\r]*)?", "iso": r"(?:[ \t]*\([^()\n\r]*\))?"}
#: Longest ``[nc]`` line (the forms above and a short comment; every written line is at most 250).
MAX_NC_LINE = 80


def tcp_switch(text: str) -> tuple[str, tuple[str, ...], str] | None:
    """What a ``[nc] tcp_on`` / ``tcp_off`` line is: ``(on | off | either, dialects, what)`` of its
    form in :data:`TCP_FORMS` (a comment of the dialect after it), or None for any other line."""
    t = text.strip()
    for pat, kind, dialects, what in TCP_FORMS:
        for d in dialects:
            tail = _TCP_COMMENT.get(d, r"(?:[ \t]*\([^()\n\r]*\))?")
            if re.fullmatch(pat.pattern + tail, t, pat.flags):
                return kind, dialects, what
    return None


def m_number(text: str) -> int | None:
    """The number of a line that is one M code (``M03`` -> 3), else None."""
    t = text.strip()
    m = re.match(r"[Mm](\d{1,5})(?![\d.])", t)
    return int(m.group(1)) if m and (t[m.end():].strip() == "" or t[m.end():].lstrip()[:1] in "(;") else None


def check_tcp_dialect(nc: "NCSettings", dialect: str, path: str) -> None:
    """``[nc] tcp_on`` / ``tcp_off`` must be a form of ``dialect`` (the program's, which the command
    line may change): ``TRAORI`` in an ISO program is refused by its controller.

    Raises
    ------
    InputError
        Naming the key.
    """
    for key in ("tcp_on", "tcp_off"):
        v = getattr(nc, key)
        if v is None:
            continue
        kind, dialects, what = tcp_switch(v)
        if dialect not in dialects:
            raise InputError(f"{v!r} is {what}, which the {dialect} dialect does not have (an NC program of "
                             f"dialect {dialect} with output tcp; dialects of this form: {', '.join(dialects)})",
                             path=path, key=f"nc.{key}")


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_value(path: str, key: str, kind: str, check: str, v):
    def bad(msg):
        raise InputError(msg, path=path, key=key)

    if kind == "bool":
        if not isinstance(v, bool):
            bad(f"must be true or false, got {type(v).__name__}")
        return v
    if kind == "str":
        if not isinstance(v, str):
            bad(f"must be a string, got {type(v).__name__}")
        if check == "head-bc" and v != "head-bc":
            bad(f"unsupported kinematics type {v!r} (supported: 'head-bc')")
        if check == "dialect" and v not in DIALECTS:
            bad(f"unknown dialect {v!r} (one of: {', '.join(DIALECTS)})")
        if check == "planner" and v not in PLANNERS:
            bad(f"unknown planner {v!r} (one of: {', '.join(PLANNERS)})")
        if check == "output" and v not in OUTPUTS:
            bad(f"unknown output {v!r} (one of: {', '.join(OUTPUTS)})")
        if (key.startswith("nc.laser") or check == "line") and any(ch in v for ch in "\r\n"):
            bad("must be one line")
        if key.startswith("nc.laser") and not _M_CODE.fullmatch(v.strip()):
            bad(f"must be one M code (such as 'M3'), got {v!r}: other words on the laser line "
                "(a G94, an S power) would change the program's modes unseen")
        if key.startswith("nc.laser") and int(v.strip()[1:]) in RESERVED_M:
            bad(f"{v.strip()} {RESERVED_M[int(v.strip()[1:])]}: it cannot switch the laser")
        if check == "line":
            if len(v) > MAX_NC_LINE:
                bad(f"a line of {len(v)} characters (at most {MAX_NC_LINE}): a tool-centre point switch is "
                    "one short command")
            form = tcp_switch(v)
            if form is None or (key == "nc.tcp_on" and form[0] == "off") or (key == "nc.tcp_off" and form[0] == "on"):
                want = "on" if key == "nc.tcp_on" else "off"
                forms = ", ".join(w for _, k, _, w in TCP_FORMS if k in (want, "either"))
                bad(f"{v!r} is no switch of tool-centre point control {want}: the line goes into the program "
                    f"as it is, so it must be one of: {forms}, alone (a comment may follow)")
            code = m_number(v)
            if code is not None and code in RESERVED_M:
                bad(f"{v.strip()} {RESERVED_M[code]}: it cannot switch tool-centre point control")
        return v
    if kind == "num":
        if not _is_num(v):
            bad(f"must be a number, got {type(v).__name__}")
        v = _float(v, bad)
        if not math.isfinite(v):
            bad("must be finite")
        if check == ">0" and not v > 0:
            bad(f"must be positive, got {v:g}")
        if check == ">=0" and not v >= 0:
            bad(f"must not be negative, got {v:g}")
        hi, why = UPPER_BOUNDS.get(key, (MAX_MAGNITUDE, ""))
        if abs(v) > hi:
            bad(f"{v:g} is out of range (|value| <= {hi:g}" + (f": {why}" if why else "") + ")")
        return v
    if kind == "int":
        if not isinstance(v, int) or isinstance(v, bool):
            bad(f"must be an integer, got {type(v).__name__}")
        if check == "dir" and v not in (1, -1):
            bad(f"must be 1 or -1, got {v}")
        if check == ">=0" and v < 0:
            bad(f"must not be negative, got {v}")
        hi, why = UPPER_BOUNDS.get(key, (MAX_MAGNITUDE, ""))
        if abs(v) > hi:
            bad(f"{str(v)[:12]} is out of range (|value| <= {hi:g}" + (f": {why}" if why else "") + ")")
        return v
    if kind == "vec5":
        if not isinstance(v, list) or len(v) != 5 or not all(_is_num(x) for x in v):
            bad("must be a list of five numbers [X, Y, Z, B, C] (NC words: mm, deg)")
        return _vector(v, bad)
    if kind == "vec3":
        if not isinstance(v, list) or len(v) != 3 or not all(_is_num(x) for x in v):
            bad("must be a list of three numbers [x, y, z]")
        return _vector(v, bad)
    # range
    if not isinstance(v, list) or len(v) != 2:
        bad("must be a list of two numbers [min, max]")
    for x in v:
        if not _is_num(x):
            bad(f"must hold numbers, got {type(x).__name__}")
    lo, hi = _float(v[0], bad), _float(v[1], bad)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        bad("limits must be finite")
    if max(abs(lo), abs(hi)) > MAX_MAGNITUDE:
        bad(f"limits [{lo:g}, {hi:g}] are out of range (|value| <= {MAX_MAGNITUDE:g})")
    if lo > hi:
        bad(f"min {lo:g} is greater than max {hi:g}")
    if check == "b" and not (-180.0 < lo and hi < 180.0):
        bad(f"B limits must lie inside (-180, 180) degrees, got [{lo:g}, {hi:g}]")
    if check == "c" and hi - lo > MAX_C_SPAN_DEG:
        bad(f"a C range of {hi - lo:g} degrees is more than {MAX_C_SPAN_DEG:g} (20 turns); "
            "no head has one, and every turn adds two candidates a point")
    return (lo, hi)


def _check_together(values: dict, path: str) -> None:
    """Rules between keys: a retract and a clearance within the travel, two different laser codes."""
    r = values.get("nc.retract_mm", 0.0)      # (only a retract or a clearance the file gives)
    spans = [(hi - lo, a) for a in ("x", "y", "z") for lo, hi in [values.get(f"limits.{a}_mm", _FREE)]]
    span, axis = min(spans)
    if r > span:
        raise InputError(f"a retract of {r:g} mm is longer than the {axis.upper()} travel ({span:g} mm)",
                         path=path, key="nc.retract_mm")
    c = values.get("nc.clearance_mm", 0.0)
    if c > span:
        raise InputError(f"a clearance of {c:g} mm is longer than the {axis.upper()} travel ({span:g} mm)",
                         path=path, key="nc.clearance_mm")
    on, off = values.get("nc.laser_on", _default("nc.laser_on")), values.get("nc.laser_off", _default("nc.laser_off"))
    if int(on.strip()[1:]) == int(off.strip()[1:]):
        raise InputError(f"laser on and laser off are the same M code ({on!r}, {off!r})", path=path,
                         key="nc.laser_off")
    codes = {int(on.strip()[1:]): "nc.laser_on", int(off.strip()[1:]): "nc.laser_off"}
    for key in ("nc.tcp_on", "nc.tcp_off"):
        v = values.get(key)
        code = None if v is None else m_number(v)
        if code is not None:
            if code in codes:
                raise InputError(f"{v!r} is the M code of {codes[code]} too: one code, one function",
                                 path=path, key=key)
            codes[code] = key
    if "nc.dialect" in values:
        nc = NCSettings(tcp_on=values.get("nc.tcp_on"), tcp_off=values.get("nc.tcp_off"))
        check_tcp_dialect(nc, values["nc.dialect"], path)
    lo, hi = values.get("limits.b_deg", (-1.0, 1.0))
    if not lo < hi:
        raise InputError(f"the B range [{lo:g}, {hi:g}] is empty: a head-bc machine tilts its head (a fixed "
                         "B is a 3-axis machine, for which no pose needs choosing)", path=path, key="limits.b_deg")
    l1, l2 = values.get("kinematics.l1_mm", 0.0), values.get("kinematics.l2_mm", 0.0)
    if "cut.tip_tol_mm" in values or "cut.axis_tol_deg" in values:
        check_tolerance_floor(values.get("cut.tip_tol_mm", 0.01), values.get("cut.axis_tol_deg", 0.05), l1, l2,
                              values.get("nc.output", "joint"), values.get("name", os.path.basename(path)),
                              ("tip_tol_mm", "axis_tol_deg"), (path, path), ("cut.tip_tol_mm", "cut.axis_tol_deg"))
    park = values.get("nc.park")
    if park is not None:
        check_park(park, l1, l2, values.get("nc.output", "joint"), values.get("work.offset_mm", (0.0, 0.0, 0.0)),
                   [values.get(f"limits.{a}", (-_INF, _INF)) for a in ("x_mm", "y_mm", "z_mm")],
                   values.get("limits.b_deg"), values.get("limits.c_deg"), values.get("kinematics.b_direction", 1),
                   values.get("kinematics.c_direction", 1), path)


def check_park(park, l1, l2, output, offset, travel, b_lim, c_lim, b_dir, c_dir, path) -> None:
    """``[nc] park = [X, Y, Z, B, C]`` (NC words in the part frame: the pivot in ``joint`` output,
    the tip in ``tcp``) must lie within the travel at the work offset and within the B and C limits.

    Raises
    ------
    InputError
        Naming ``nc.park``.
    """
    x, y, z, b, c = park
    for a, (v, lim) in enumerate(zip((b, c), (b_lim, c_lim))):
        if lim is not None and not lim[0] - 1e-9 <= v <= lim[1] + 1e-9:
            raise InputError(f"the park pose's {'BC'[a]} {v:g} deg is outside the {'BC'[a]} limits "
                             f"[{lim[0]:g}, {lim[1]:g}] deg", path=path, key="nc.park")
    xyz = [x, y, z]
    what = "X Y Z"
    if output == "tcp":   # the travel holds for the pivot (eq 7 at the model angles)
        from laserpose.core.kinematics import pivot
        xyz = [float(v) for v in pivot([x, y, z], math.radians(b * b_dir), math.radians(c * c_dir), l1, l2)]
        what = "pivot X Y Z (tcp output: the park words are the tip)"
    for a in range(3):
        v = xyz[a] + offset[a]
        lo, hi = travel[a]
        if not lo - 1e-6 <= v <= hi + 1e-6:
            raise InputError(f"the park pose takes {'XYZ'[a]} to {v:.4f} mm ({what} at the work offset), outside "
                             f"the {'XYZ'[a]} travel [{lo:g}, {hi:g}] mm", path=path, key="nc.park")


#: Decimals of the written X/Y/Z words (mm) and B/C words (degrees): the NC post's formats.
XYZ_DECIMALS = 4
ANGLE_DECIMALS = 5


def rounding_tip_mm(l1_mm: float, l2_mm: float, output: str) -> float:
    """Largest tip error the rounding of the written words alone can make, mm: X/Y/Z to
    ``XYZ_DECIMALS`` (half a unit of the last place on each axis), and in ``joint`` output B and C to
    ``ANGLE_DECIMALS`` (the tip is at most ``l2`` from the B axis, ``l1 + l2`` from the C axis)."""
    xyz = 0.5 * 10.0 ** -XYZ_DECIMALS * math.sqrt(3.0)
    if output == "tcp":
        return xyz
    ang = math.radians(0.5 * 10.0 ** -ANGLE_DECIMALS)
    return xyz + ang * (abs(l2_mm) + abs(l1_mm) + abs(l2_mm))


def rounding_axis_deg() -> float:
    """Largest tool-axis error the rounding of the B and C words alone can make, degrees."""
    return 2 * 0.5 * 10.0 ** -ANGLE_DECIMALS


def smallest_tolerances(l1_mm: float, l2_mm: float, output: str, turn_deg_per_mm: float = 0.0) -> tuple[float, float]:
    """The smallest tip (mm) and axis (deg) tolerances a written program can be held to: twice what
    the words' rounding alone can make (the linearisation keeps the rest, at least as much, for its
    blocks), rounded up to 2 significant digits (docs/choices.md). The axis also moves by the tip's
    rounding: a block's place u on its segment comes from its tip, and a(u) turns by up to
    ``turn_deg_per_mm`` (the CL path's fastest turn of the tool axis per mm)."""
    def up(v):
        e = math.floor(math.log10(v)) - 1
        return math.ceil(v / 10.0 ** e - 1e-9) * 10.0 ** e
    tip = rounding_tip_mm(l1_mm, l2_mm, output)
    return up(2 * tip), up(2 * (rounding_axis_deg() + tip * turn_deg_per_mm))


def check_tolerance_floor(tip_mm: float, axis_deg: float, l1_mm: float, l2_mm: float, output: str, name: str,
                          names: tuple[str, str], paths: tuple = (None, None), keys: tuple = (None, None),
                          turn: tuple[float, str] = (0.0, "")) -> None:
    """Refuse a tip or axis tolerance below :func:`smallest_tolerances` (issue 23: ``--tip-tol 1e-9``
    ran 119 s and then failed its own check; ``1e-300`` never ended). ``turn``: the CL path's
    fastest turn of the tool axis, deg/mm, and where it is.

    Raises
    ------
    InputError
        Naming the option (``names``) or, with ``keys``, the machine file's key.
    """
    lo_tip, lo_ax = smallest_tolerances(l1_mm, l2_mm, output, turn[0])
    tip = rounding_tip_mm(l1_mm, l2_mm, output)
    by_u = (f"; the tool axis turns by up to {turn[0]:.4g} deg/mm ({turn[1]}), so the tip's rounding moves a(u) "
            f"by up to {tip * turn[0]:.2g} deg") if turn[0] > 0 else ""
    for k, (v, lo, unit, words) in enumerate((
            (tip_mm, lo_tip, "mm", f"X Y Z are written to {XYZ_DECIMALS} decimals"
             + ("" if output == "tcp" else f" and B C to {ANGLE_DECIMALS}")
             + f", which alone put the tip up to {tip:.6f} mm off"),
            (axis_deg, lo_ax, "deg", f"B C are written to {ANGLE_DECIMALS} decimals, which alone turn the "
             f"tool axis up to {rounding_axis_deg():g} deg" + by_u))):
        if v < lo:
            msg = (f"{names[k]} {v:g} {unit} is below {lo:g} {unit}, the smallest the written program can meet "
                   f"on machine {name} in {output} output ({words})")
            raise InputError(msg, path=paths[k], key=keys[k])


def _vector(v, bad) -> tuple:
    out = tuple(_float(x, bad) for x in v)
    if not all(math.isfinite(x) for x in out):
        bad("must be finite")
    if max(map(abs, out)) > MAX_MAGNITUDE:
        bad(f"{max(map(abs, out)):g} is out of range (|value| <= {MAX_MAGNITUDE:g})")
    return out


def _float(v, bad) -> float:
    try:
        return float(v)
    except OverflowError:   # a TOML integer beyond the largest double
        bad(f"must be finite ({str(v)[:12]}... is too large)")


def parse_machine(data: dict, path: str) -> Machine:
    """Validate a parsed TOML document and build a :class:`Machine`.

    Parameters
    ----------
    data : dict
        What ``tomllib`` returned.
    path : str
        The file name used in error messages.

    Raises
    ------
    InputError
        Naming the key: unknown or missing keys, wrong types, non-finite
        numbers, min > max, B limits outside (-180, 180), non-positive feed,
        k_dl, inertia, torque or k_e, negative masses or tolerances, values
        beyond :data:`MAX_MAGNITUDE` or :data:`UPPER_BOUNDS`, a retract longer
        than a travel, laser codes that are not one M code each or are equal.
    """
    values: dict[str, object] = {}
    for top, v in data.items():
        if top in _SCHEMA and top != "":
            if not isinstance(v, dict):
                raise InputError("must be a table", path=path, key=top)
            for k, item in v.items():
                if k not in _SCHEMA[top]:
                    raise InputError("unknown key", path=path, key=f"{top}.{k}")
                kind, check, _ = _SCHEMA[top][k]
                values[f"{top}.{k}"] = _check_value(path, f"{top}.{k}", kind, check, item)
        elif top in _SCHEMA[""]:
            kind, check, _ = _SCHEMA[""][top]
            values[top] = _check_value(path, top, kind, check, v)
        else:
            raise InputError("unknown key", path=path, key=top)
    for table, keys in _SCHEMA.items():
        for k, (_, _, required) in keys.items():
            full = f"{table}.{k}" if table else k
            if required and full not in values:
                raise InputError("missing required key", path=path, key=full)
    _check_together(values, path)

    fields: dict[str, dict] = {"": {}, "nc": {}, "cut": {}, "axes": {}, "controller": {}}
    for k in KEYS:
        if k.attr:
            where, _, attr = k.attr.rpartition(".")
            fields[where][attr] = values.get(k.name, k.default)
    top = fields[""]
    if top["name"] is None:
        top["name"] = os.path.splitext(os.path.basename(path))[0]
    if top["rapid_mm_min"] is None:
        top["rapid_mm_min"] = top["feed_mm_min"]
    return Machine(**top, nc=NCSettings(**fields["nc"]), cut=CutSettings(**fields["cut"]), source=path,
                   axes=AxisLimits(**fields["axes"]), controller=ControllerSettings(**fields["controller"]))


def parse_machine_text(text: str, path: str) -> Machine:
    """Parse TOML text (see :func:`parse_machine`)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML: {exc}", path=path) from None
    return parse_machine(data, path)


def load_machine(spec: str = "esamo-2545") -> Machine:
    """A machine by preset name or by the path of a TOML file (``--machine NAME|PATH``)."""
    if spec in PRESETS:
        text = resources.files("laserpose.machine").joinpath(f"presets/{spec}.toml").read_text("utf-8")
        return parse_machine_text(text, spec)
    from laserpose.io.files import read_text_file
    text = read_text_file(spec, what="machine file", hint=f"presets: {', '.join(PRESETS)}")
    return parse_machine_text(text, spec)


def keys_markdown() -> str:
    """The table of every machine-file key, as docs/machine.md holds it (tests/test_machine.py):
    ``python -c "from laserpose.machine.schema import keys_markdown as k; print(k(), end='')"``."""
    def value(v):
        if v is None:
            return "none"
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, tuple):
            return "[" + ", ".join(value(x) if not isinstance(x, float) or math.isfinite(x) else "" for x in v) + "]"
        return f"{v:g}"

    rows = ["| key | type | unit | bounds | default | what |", "|---|---|---|---|---|---|"]
    for k in KEYS:
        bounds = {">0": "> 0", ">=0": ">= 0", "dir": "1 or -1", "b": "inside (-180, 180)",
                  "c": f"span <= {MAX_C_SPAN_DEG:g}", "dialect": " / ".join(DIALECTS),
                  "output": " / ".join(OUTPUTS), "head-bc": '"head-bc"', "line": "one line",
                  "planner": " / ".join(PLANNERS)}.get(k.check, "")
        if k.kind in ("num", "int", "range", "vec3", "vec5"):
            cap = f"abs <= {(k.upper if k.upper is not None else MAX_MAGNITUDE):g}"
            bounds = f"{bounds}, {cap}" if bounds else cap
        if k.name.startswith("nc.laser"):
            bounds = "one M code"
        default = "required" if k.required else (k.default_doc or value(k.default)) if k.default != _FREE \
            else k.default_doc
        rows.append(f"| `{k.name}` | {k.kind} | {k.unit} | {bounds} | {default} | {k.doc} |")
    return "\n".join(rows) + "\n"

