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

_INF = math.inf
MAX_C_SPAN_DEG = 7200.0


@dataclass(frozen=True)
class NCSettings:
    """The optional ``[nc]`` table (SPEC section 8)."""

    dialect: str = "linuxcnc"
    laser_on: str = "M3"
    laser_off: str = "M5"
    pierce_dwell_s: float = 0.0
    retract_mm: float = 0.0
    output: str = "joint"                 # joint | tcp (SPEC 9)
    tool: int = 1                         # iso: G43.4 H<tool>
    tcp_on: str | None = None             # None: the dialect's own wrapper (SPEC 9)
    tcp_off: str | None = None
    clearance_mm: float = 10.0            # approach from / retract to, along the tool axis
    park: tuple[float, ...] | None = None  # X Y Z B C words of a last move, or none


@dataclass(frozen=True)
class CutSettings:
    """The optional ``[cut]`` table (SPEC 9): tolerances of the blocks between the CL points, the
    paper's model (swings allowed) and the retract of a reconfiguration."""

    tip_tol_mm: float = 0.01
    axis_tol_deg: float = 0.05
    allow_swings: bool = False            # the paper's model: no admissibility, no reconfiguration
    reconfigure_mm: float | None = None   # retract of a reconfiguration; None: [nc] clearance_mm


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
    work_offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    cut: CutSettings = field(default_factory=CutSettings)
    b_direction: int = 1                  # NC value = direction x model angle (SPEC 9)
    c_direction: int = 1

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


# (table, key) -> kind. Kinds: "str", "num", "range", and the check applied.
_SCHEMA: dict[str, dict[str, tuple[str, str, bool]]] = {
    "": {"name": ("str", "", False)},
    "kinematics": {
        "type": ("str", "head-bc", True),
        "l1_mm": ("num", "", True),
        "l2_mm": ("num", "", True),
        "singular_tol_deg": ("num", ">=0", False),
        "b_direction": ("int", "dir", False),
        "c_direction": ("int", "dir", False),
    },
    "limits": {
        "x_mm": ("range", "", False),
        "y_mm": ("range", "", False),
        "z_mm": ("range", "", False),
        "b_deg": ("range", "b", True),
        "c_deg": ("range", "c", True),
    },
    "dynamics": {
        "feed_mm_min": ("num", ">0", True),
        "rapid_mm_min": ("num", ">0", False),
        "k_dl_mm_per_rad": ("num", ">0", True),
        "mass_b_kg": ("num", ">=0", False),
        "mass_c_kg": ("num", ">=0", False),
        "inertia_b_kgm2": ("num", ">0", True),
        "inertia_c_kgm2": ("num", ">0", True),
        "torque_b_max_nm": ("num", ">0", True),
        "torque_c_max_nm": ("num", ">0", True),
        "k_e_b_nms": ("num", ">0", True),
        "k_e_c_nms": ("num", ">0", True),
    },
    "nc": {
        "dialect": ("str", "dialect", False),
        "laser_on": ("str", "", False),
        "laser_off": ("str", "", False),
        "pierce_dwell_s": ("num", ">=0", False),
        "retract_mm": ("num", ">=0", False),
        "output": ("str", "output", False),
        "tool": ("int", ">=0", False),
        "tcp_on": ("str", "line", False),
        "tcp_off": ("str", "line", False),
        "clearance_mm": ("num", ">=0", False),
        "park": ("vec5", "", False),
    },
    "cut": {
        "tip_tol_mm": ("num", ">0", False),
        "axis_tol_deg": ("num", ">0", False),
        "allow_swings": ("bool", "", False),
        "reconfigure_mm": ("num", ">0", False),
    },
    "work": {
        "offset_mm": ("vec3", "", False),    # where the part frame sits in machine coordinates (SPEC 10)
    },
}
_OPTIONAL_TABLES = {"nc", "cut"}

#: Largest magnitude of any number in a machine file, in the key's unit (as for CL coordinates):
#: beyond it squares and sums in the model overflow, and no machine has such a value.
MAX_MAGNITUDE = 1e9
#: Tighter upper bounds, in the key's unit, and why (docs/choices.md). The retract is also bounded
#: by the X/Y/Z travel (:func:`parse_machine`).
UPPER_BOUNDS = {
    "kinematics.l1_mm": (1e4, "a head offset of more than 10 m"),
    "kinematics.l2_mm": (1e4, "a head offset of more than 10 m"),
    "kinematics.singular_tol_deg": (1.0, "a tool axis tilted by more than 1 degree is no vertical axis: "
                                         "its C matters"),
    "dynamics.feed_mm_min": (1e6, "a feed of more than 1e6 mm/min (16.7 m/s)"),
    "dynamics.rapid_mm_min": (1e6, "a feed of more than 1e6 mm/min (16.7 m/s)"),
    "dynamics.k_dl_mm_per_rad": (1e5, "more than 100 m of path per radian"),
    "dynamics.mass_b_kg": (1e6, "more than 1000 t"),
    "dynamics.mass_c_kg": (1e6, "more than 1000 t"),
    "dynamics.inertia_b_kgm2": (1e6, "more than 1e6 kg m^2"),
    "dynamics.inertia_c_kgm2": (1e6, "more than 1e6 kg m^2"),
    "dynamics.torque_b_max_nm": (1e6, "more than 1e6 N m"),
    "dynamics.torque_c_max_nm": (1e6, "more than 1e6 N m"),
    "dynamics.k_e_b_nms": (1e6, "more than 1e6 N m s/rad"),
    "dynamics.k_e_c_nms": (1e6, "more than 1e6 N m s/rad"),
    "nc.pierce_dwell_s": (60.0, "a pierce dwell of more than a minute; ms for s?"),
    "nc.retract_mm": (1e4, "a retract of more than 10 m"),
    "nc.clearance_mm": (1e4, "a clearance of more than 10 m"),
    "nc.tool": (99999, "a tool number of more than 5 digits"),
    "cut.tip_tol_mm": (1.0, "a tip more than 1 mm off the cut is no cut"),
    "cut.axis_tol_deg": (1.0, "a beam more than 1 degree off its axis"),
    "cut.reconfigure_mm": (1e4, "a retract of more than 10 m"),
}
#: One M code: the laser is switched by it alone (``M3``, ``M03``, ``m7``).
_M_CODE = re.compile(r"[Mm]\d+")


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
        if check == "output" and v not in OUTPUTS:
            bad(f"unknown output {v!r} (one of: {', '.join(OUTPUTS)})")
        if (key.startswith("nc.laser") or check == "line") and any(ch in v for ch in "\r\n"):
            bad("must be one line")
        if key.startswith("nc.laser") and not _M_CODE.fullmatch(v.strip()):
            bad(f"must be one M code (such as 'M3'), got {v!r}: other words on the laser line "
                "(a G94, an S power) would change the program's modes unseen")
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
    r = values.get("nc.retract_mm", 0.0)
    spans = [(hi - lo, a) for a in ("x", "y", "z") for lo, hi in [values.get(f"limits.{a}_mm", (-_INF, _INF))]]
    span, axis = min(spans)
    if r > span:
        raise InputError(f"a retract of {r:g} mm is longer than the {axis.upper()} travel ({span:g} mm)",
                         path=path, key="nc.retract_mm")
    c = values.get("nc.clearance_mm", 0.0)
    if c > span:
        raise InputError(f"a clearance of {c:g} mm is longer than the {axis.upper()} travel ({span:g} mm)",
                         path=path, key="nc.clearance_mm")
    on, off = values.get("nc.laser_on", "M3"), values.get("nc.laser_off", "M5")
    if int(on.strip()[1:]) == int(off.strip()[1:]):
        raise InputError(f"laser on and laser off are the same M code ({on!r}, {off!r})", path=path,
                         key="nc.laser_off")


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

    g = values.get
    free = (-_INF, _INF)
    feed = g("dynamics.feed_mm_min")
    nc = NCSettings(
        dialect=g("nc.dialect", "linuxcnc"), laser_on=g("nc.laser_on", "M3"),
        laser_off=g("nc.laser_off", "M5"), pierce_dwell_s=g("nc.pierce_dwell_s", 0.0),
        retract_mm=g("nc.retract_mm", 0.0), output=g("nc.output", "joint"), tool=g("nc.tool", 1),
        tcp_on=g("nc.tcp_on"), tcp_off=g("nc.tcp_off"), clearance_mm=g("nc.clearance_mm", 10.0),
        park=g("nc.park"))
    cut = CutSettings(tip_tol_mm=g("cut.tip_tol_mm", 0.01), axis_tol_deg=g("cut.axis_tol_deg", 0.05),
                      allow_swings=g("cut.allow_swings", False), reconfigure_mm=g("cut.reconfigure_mm"))
    return Machine(
        name=g("name", os.path.splitext(os.path.basename(path))[0]),
        l1_mm=g("kinematics.l1_mm"), l2_mm=g("kinematics.l2_mm"),
        singular_tol_deg=g("kinematics.singular_tol_deg", 0.001),
        x_mm=g("limits.x_mm", free), y_mm=g("limits.y_mm", free), z_mm=g("limits.z_mm", free),
        b_deg=g("limits.b_deg"), c_deg=g("limits.c_deg"),
        feed_mm_min=feed, rapid_mm_min=g("dynamics.rapid_mm_min", feed),
        k_dl_mm_per_rad=g("dynamics.k_dl_mm_per_rad"),
        mass_b_kg=g("dynamics.mass_b_kg"), mass_c_kg=g("dynamics.mass_c_kg"),
        inertia_b_kgm2=g("dynamics.inertia_b_kgm2"), inertia_c_kgm2=g("dynamics.inertia_c_kgm2"),
        torque_b_max_nm=g("dynamics.torque_b_max_nm"), torque_c_max_nm=g("dynamics.torque_c_max_nm"),
        k_e_b_nms=g("dynamics.k_e_b_nms"), k_e_c_nms=g("dynamics.k_e_c_nms"),
        nc=nc, source=path, work_offset_mm=g("work.offset_mm", (0.0, 0.0, 0.0)), cut=cut,
        b_direction=g("kinematics.b_direction", 1), c_direction=g("kinematics.c_direction", 1))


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
