"""Machine files (SPEC 5 and the [nc] table of SPEC 8)."""

from __future__ import annotations

import math
import re

import pytest

from laserpose.errors import InputError
from laserpose.machine import load_machine, parse_machine_text

BASE = {
    "": {"name": '"ESAMO-2545"'},
    "kinematics": {"type": '"head-bc"', "l1_mm": "300.0", "l2_mm": "800.0", "singular_tol_deg": "0.001"},
    "limits": {"x_mm": "[0.0, 4500.0]", "y_mm": "[0.0, 2500.0]", "z_mm": "[0.0, 1000.0]",
               "b_deg": "[-135.0, 135.0]", "c_deg": "[-360.0, 360.0]"},
    "dynamics": {"feed_mm_min": "18000.0", "k_dl_mm_per_rad": "150.0", "mass_b_kg": "6.0", "mass_c_kg": "15.0",
                 "inertia_b_kgm2": "0.06", "inertia_c_kgm2": "0.4", "torque_b_max_nm": "8.0",
                 "torque_c_max_nm": "18.0", "k_e_b_nms": "0.8", "k_e_c_nms": "1.8"},
}


def toml(changes=None, drop=(), extra_tables=None):
    """The SPEC's example file, with ``changes`` {"table.key": "toml value"} and ``drop`` keys."""
    changes = dict(changes or {})
    lines = []
    tables = {t: dict(v) for t, v in BASE.items()}
    for t, v in (extra_tables or {}).items():
        tables.setdefault(t, {}).update(v)
    for full, v in changes.items():
        t, _, k = full.rpartition(".")
        tables.setdefault(t, {})[k] = v
    for t, keys in tables.items():
        if t:
            lines.append(f"[{t}]")
        for k, v in keys.items():
            full = f"{t}.{k}" if t else k
            if full not in drop:
                lines.append(f"{k} = {v}")
    return "\n".join(lines) + "\n"


def test_preset_has_the_papers_values():
    m = load_machine("esamo-2545")
    assert m.name == "ESAMO-2545"
    assert (m.l1_mm, m.l2_mm) == (300.0, 800.0)
    assert m.x_mm == (0.0, 4500.0) and m.y_mm == (0.0, 2500.0) and m.z_mm == (0.0, 1000.0)
    assert m.b_deg == (-135.0, 135.0) and m.c_deg == (-360.0, 360.0)    # +-3/4 pi, +-2 pi
    assert m.feed_mm_min == 18000.0 and m.feed_si == pytest.approx(0.3)  # F = 0.3 m/s
    assert m.rapid_mm_min == 18000.0                                      # default: the feed
    assert m.k_dl_si == pytest.approx(0.15)
    assert (m.mass_b_kg, m.mass_c_kg) == (6.0, 15.0)
    assert (m.inertia_b_kgm2, m.inertia_c_kgm2) == (0.06, 0.4)
    assert (m.torque_b_max_nm, m.torque_c_max_nm) == (8.0, 18.0)
    assert (m.k_e_b_nms, m.k_e_c_nms) == (0.8, 1.8)
    assert m.singular_tol_deg == 0.001
    assert m.nc.dialect == "linuxcnc" and m.nc.retract_mm == 0.0 and m.nc.pierce_dwell_s == 0.0
    assert m.dynamics_vector() == pytest.approx((0.15, 0.06, 0.4, 8.0, 18.0, 0.8, 1.8))


def test_example_file_parses_like_the_preset():
    a = parse_machine_text(toml(), "m.toml")
    b = load_machine("esamo-2545")
    for f in ("name", "l1_mm", "l2_mm", "x_mm", "y_mm", "z_mm", "b_deg", "c_deg", "feed_mm_min", "rapid_mm_min",
              "k_dl_mm_per_rad", "inertia_b_kgm2", "inertia_c_kgm2", "torque_b_max_nm", "torque_c_max_nm",
              "k_e_b_nms", "k_e_c_nms", "singular_tol_deg", "mass_b_kg", "mass_c_kg"):
        assert getattr(a, f) == getattr(b, f), f


def test_load_from_path(tmp_path):
    p = tmp_path / "my-machine.toml"
    p.write_text(toml({"dynamics.rapid_mm_min": "40000"}, drop={"name"}))
    m = load_machine(str(p))
    assert m.rapid_mm_min == 40000.0 and isinstance(m.rapid_mm_min, float)
    assert m.name == "my-machine"                       # name omitted: from the file name


def test_missing_machine_file_names_the_path(tmp_path):
    p = str(tmp_path / "nope.toml")
    with pytest.raises(InputError) as ei:
        load_machine(p)
    assert p in str(ei.value)


def test_optional_keys_may_be_omitted():
    m = parse_machine_text(toml(drop={"name", "kinematics.singular_tol_deg", "dynamics.mass_b_kg",
                                      "dynamics.mass_c_kg", "limits.x_mm", "limits.y_mm", "limits.z_mm"}), "m.toml")
    assert m.singular_tol_deg == 0.001
    assert m.x_mm == (-math.inf, math.inf) and m.z_mm == (-math.inf, math.inf)
    assert m.mass_b_kg is None


def test_integers_are_accepted_as_floats():
    m = parse_machine_text(toml({"kinematics.l1_mm": "300", "limits.c_deg": "[-360, 360]",
                                 "dynamics.feed_mm_min": "18000"}), "m.toml")
    assert m.l1_mm == 300.0 and isinstance(m.l1_mm, float)
    assert m.c_deg == (-360.0, 360.0)


def test_nc_table():
    m = parse_machine_text(toml(extra_tables={"nc": {"dialect": '"sinumerik"', "laser_on": '"M10"',
                                                     "laser_off": '"M11"', "pierce_dwell_s": "0.5",
                                                     "retract_mm": "2"}}), "m.toml")
    assert m.nc.dialect == "sinumerik" and m.nc.laser_on == "M10" and m.nc.laser_off == "M11"
    assert m.nc.pierce_dwell_s == 0.5 and m.nc.retract_mm == 2.0


REQUIRED = ["kinematics.type", "kinematics.l1_mm", "kinematics.l2_mm", "limits.b_deg", "limits.c_deg",
            "dynamics.feed_mm_min", "dynamics.k_dl_mm_per_rad", "dynamics.inertia_b_kgm2",
            "dynamics.inertia_c_kgm2", "dynamics.torque_b_max_nm", "dynamics.torque_c_max_nm",
            "dynamics.k_e_b_nms", "dynamics.k_e_c_nms"]


def assert_names_key(text, key):
    with pytest.raises(InputError) as ei:
        parse_machine_text(text, "bad.toml")
    msg = str(ei.value)
    assert "bad.toml" in msg
    assert re.search(rf"\b{re.escape(key)}\b", msg), msg
    return msg


@pytest.mark.parametrize("key", REQUIRED)
def test_missing_key(key):
    msg = assert_names_key(toml(drop={key}), key)
    assert "missing" in msg


@pytest.mark.parametrize("key", ["kinematics.l3_mm", "dynamics.feed", "limits.a_deg", "nc.speed", "colour"])
def test_unknown_key(key):
    text = toml({key: "1.0"})
    msg = assert_names_key(text, key)
    assert "unknown" in msg


def test_unknown_table():
    assert_names_key(toml() + "[extras]\nx = 1\n", "extras")


BAD_VALUES = [
    # wrong types
    ("kinematics.l1_mm", '"300"'), ("kinematics.type", "3"), ("limits.b_deg", "135.0"),
    ("limits.b_deg", "[-135.0]"), ("limits.c_deg", '["a", 360.0]'), ("name", "[1]"),
    ("dynamics.feed_mm_min", "[18000.0]"),
    # booleans are not numbers
    ("kinematics.l2_mm", "true"), ("dynamics.torque_b_max_nm", "false"), ("limits.x_mm", "[true, 100.0]"),
    ("kinematics.singular_tol_deg", "true"),
    # non-finite
    ("kinematics.l1_mm", "inf"), ("dynamics.inertia_c_kgm2", "nan"), ("limits.z_mm", "[0.0, inf]"),
    ("limits.c_deg", "[-inf, 360.0]"), ("dynamics.k_e_c_nms", "-inf"),
    # min > max
    ("limits.x_mm", "[4500.0, 0.0]"), ("limits.c_deg", "[10.0, -10.0]"), ("limits.b_deg", "[5.0, 4.0]"),
    # B outside (-180, 180)
    ("limits.b_deg", "[-180.0, 135.0]"), ("limits.b_deg", "[-135.0, 180.0]"), ("limits.b_deg", "[-200.0, 0.0]"),
    # zero or negative feed, rapid feed, k_dl, inertia, torque, k_e
    ("dynamics.feed_mm_min", "0.0"), ("dynamics.feed_mm_min", "-1.0"), ("dynamics.rapid_mm_min", "0"),
    ("dynamics.k_dl_mm_per_rad", "0.0"), ("dynamics.k_dl_mm_per_rad", "-150.0"),
    ("dynamics.inertia_b_kgm2", "0.0"), ("dynamics.inertia_c_kgm2", "-0.4"),
    ("dynamics.torque_b_max_nm", "0.0"), ("dynamics.torque_c_max_nm", "-18.0"),
    ("dynamics.k_e_b_nms", "0.0"), ("dynamics.k_e_c_nms", "-1.8"),
    # negative masses, negative singular tolerance
    ("dynamics.mass_b_kg", "-6.0"), ("dynamics.mass_c_kg", "-0.001"), ("kinematics.singular_tol_deg", "-0.001"),
    # [nc]
    ("nc.dialect", '"fanuc"'), ("nc.dialect", "1"), ("nc.pierce_dwell_s", "-0.5"), ("nc.retract_mm", "-1"),
    ("nc.laser_on", "true"),
]


@pytest.mark.parametrize("key, value", BAD_VALUES)
def test_bad_value_names_the_key(key, value):
    assert_names_key(toml({key: value}), key)


def test_zero_masses_and_tolerance_are_fine():
    m = parse_machine_text(toml({"dynamics.mass_b_kg": "0", "kinematics.singular_tol_deg": "0.0"}), "m.toml")
    assert m.mass_b_kg == 0.0 and m.singular_tol_deg == 0.0


def test_b_limits_just_inside_180_are_fine():
    m = parse_machine_text(toml({"limits.b_deg": "[-179.9, 179.9]"}), "m.toml")
    assert m.b_deg == (-179.9, 179.9)


def test_table_given_as_value():
    assert_names_key('kinematics = 3\n' + toml(drop=set(f"kinematics.{k}" for k in BASE["kinematics"]))
                     .replace("[kinematics]\n", ""), "kinematics")


@pytest.mark.parametrize("text", ["[kinematics\nl1_mm = 3\n", "name = \n", "a = = 1\n", "[x]\n[x]\n"])
def test_bad_toml(text):
    with pytest.raises(InputError) as ei:
        parse_machine_text(text, "bad.toml")
    assert "bad.toml" in str(ei.value) and "TOML" in str(ei.value)


def test_bad_toml_file_through_load(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text(toml().replace("l1_mm = 300.0", "l1_mm = 300.0.0"))
    with pytest.raises(InputError) as ei:
        load_machine(str(p))
    assert str(p) in str(ei.value)


def test_preset_linuxcnc_5axiskins():
    """Issue 10 item 4: LinuxCNC 2.9's 5axiskins sample (l1 0, pivot 250 mm, B reversed)."""
    m = load_machine("linuxcnc-5axiskins")
    assert (m.l1_mm, m.l2_mm, m.b_direction, m.c_direction) == (0.0, 250.0, -1, 1)
    assert m.x_mm == (-500.0, 500.0) and m.y_mm == (-500.0, 500.0)
    assert m.z_mm == (-500.0 + 250.0, 100.0 + 250.0)     # the sample's joint Z plus the pivot length
    assert m.b_deg == (-120.0, 120.0) and m.c_deg == (-360.0, 360.0)
    assert m.nc.output == "tcp"
    esamo = load_machine("esamo-2545")
    assert m.dynamics_vector() == esamo.dynamics_vector()


def test_directions_turn_the_limits_into_model_angles():
    """SPEC 9: limits are NC values (direction x model angle)."""
    m = parse_machine_text(toml({"kinematics.b_direction": "-1", "limits.b_deg": "[-30.0, 120.0]",
                                 "kinematics.c_direction": "-1", "limits.c_deg": "[-10.0, 350.0]"}), "m.toml")
    assert m.model_b_deg == (-120.0, 30.0) and m.model_c_deg == (-350.0, 10.0)
    assert parse_machine_text(toml(), "m.toml").model_b_deg == (-135.0, 135.0)


def test_new_optional_keys_and_defaults():
    m = parse_machine_text(toml(), "m.toml")
    assert (m.cut.tip_tol_mm, m.cut.axis_tol_deg) == (0.01, 0.05)
    assert (m.nc.output, m.nc.tool, m.nc.tcp_on, m.nc.tcp_off, m.nc.clearance_mm, m.nc.park) == (
        "joint", 1, None, None, 10.0, None)
    m = parse_machine_text(toml({"cut.tip_tol_mm": "0.002", "cut.axis_tol_deg": "0.1", "nc.output": '"tcp"',
                                 "nc.tool": "7", "nc.tcp_on": '"TRAORI(1)"', "nc.tcp_off": '"TRAFOOF"',
                                 "nc.clearance_mm": "25", "nc.park": "[1000, 1000, 100, 0, 0]"}), "m.toml")
    assert (m.cut.tip_tol_mm, m.cut.axis_tol_deg) == (0.002, 0.1)
    assert (m.nc.output, m.nc.tool, m.nc.tcp_on, m.nc.tcp_off, m.nc.clearance_mm) == (
        "tcp", 7, "TRAORI(1)", "TRAFOOF", 25.0)
    assert m.nc.park == (1000.0, 1000.0, 100.0, 0.0, 0.0)   # (tcp: the tip; the pivot 800 mm above, 300 off in -Y)


# --- the schema: each key declared once -----------------------------------------------------------

def test_every_key_is_declared_once_and_its_default_is_what_a_file_without_it_gets():
    """KEYS is the one table: the parser's key list, the bounds and the dataclass defaults come
    from it. A file with the required keys only gets every other key's default (each checked
    against what it arrives as), and every default passes the key's own checks."""
    from laserpose.machine import schema
    names = [k.name for k in schema.KEYS]
    assert len(names) == len(set(names))
    assert sorted(f"{t}.{k}" if t else k for t, ks in schema._SCHEMA.items() for k in ks) == sorted(names)
    assert schema.UPPER_BOUNDS == {k.name: (k.upper, k.why) for k in schema.KEYS if k.upper is not None}
    required = [k for k in schema.KEYS if k.required]
    assert {k.name for k in required} == {"kinematics.type", "kinematics.l1_mm", "kinematics.l2_mm", "limits.b_deg",
                                          "limits.c_deg", "dynamics.feed_mm_min", "dynamics.k_dl_mm_per_rad",
                                          "dynamics.inertia_b_kgm2", "dynamics.inertia_c_kgm2",
                                          "dynamics.torque_b_max_nm", "dynamics.torque_c_max_nm",
                                          "dynamics.k_e_b_nms", "dynamics.k_e_c_nms"}
    drop = [k.name for k in schema.KEYS if not k.required]
    m = parse_machine_text(toml(drop=drop), "bare.toml")
    for k in schema.KEYS:
        if k.required or not k.attr:
            continue
        where, _, attr = k.attr.rpartition(".")
        got = getattr({"nc": m.nc, "cut": m.cut, "axes": m.axes, "controller": m.controller}.get(where, m), attr)
        if k.name == "name":
            assert got == "bare"
        elif k.name == "dynamics.rapid_mm_min":
            assert got == m.feed_mm_min == 18000.0
        else:
            assert got == k.default, k.name
        if k.default is not None and k.kind != "range":
            value = k.default
            text = ("true" if value else "false") if isinstance(value, bool) else \
                f'"{value}"' if isinstance(value, str) else repr(list(value)) if isinstance(value, tuple) else repr(value)
            parse_machine_text(toml({k.name: text}), "m.toml")   # the default passes its own checks
    assert len(schema.KEYS) >= 38 and all(k.doc and k.kind for k in schema.KEYS)


@pytest.mark.parametrize("key", ["kinematics.l1_mm", "cut.tip_tol_mm", "nc.pierce_dwell_s", "nc.tool"])
def test_a_bound_of_the_table_is_the_bound_the_parser_applies(key):
    from laserpose.machine import schema
    k = schema.KEY[key]
    ok = k.upper if k.kind == "num" else int(k.upper)
    bad = k.upper * 1.5 if k.kind == "num" else int(k.upper) + 1
    parse_machine_text(toml({key: repr(ok)}), "m.toml")
    with pytest.raises(InputError, match=re.escape(k.why)):
        parse_machine_text(toml({key: repr(bad)}), "m.toml")


def test_docs_machine_md_lists_every_key_as_the_schema_declares_it():
    from pathlib import Path

    from laserpose.machine.schema import keys_markdown
    doc = (Path(__file__).resolve().parents[1] / "docs" / "machine.md").read_text("utf-8")
    assert keys_markdown() in doc, ("docs/machine.md is not the schema's table: regenerate it with "
                                    "python -c \"from laserpose.machine.schema import keys_markdown as k; "
                                    "print(k(), end='')\"")
# SPEC 11: [axes] and [controller]
AXES_BAD = [(f"axes.{k}", v) for k in ("x_vel_mm_s", "y_acc_mm_s2", "z_vel_mm_s", "b_vel_deg_s", "c_acc_deg_s2")
            for v in ("0.0", "-1.0", "nan", "inf", "true", '"fast"')] + [
    ("axes.a_vel_deg_s", "100.0"), ("controller.planner", '"linuxcnc-2.10"'), ("controller.planner", "2.9"),
    ("controller.period_s", "0.0"), ("controller.period_s", "-0.001"), ("controller.period_s", "1.0"),
    ("controller.blend_tol_mm", "0.0"), ("controller.blend_tol_mm", "-0.01"), ("controller.blend_tol_mm", "5.0"),
    ("controller.lookahead", "50"),
]


@pytest.mark.parametrize("key, value", AXES_BAD)
def test_bad_axes_and_controller_values_name_the_key(key, value):
    assert_names_key(toml({key: value}), key)


def test_axis_limits_defaults_come_from_the_motors():
    """SPEC 11: absent keys give X/Y/Z 1000 mm/s, 20000 mm/s^2; B/C M_max/k_E and M_max/J."""
    m = parse_machine_text(toml(), "m.toml")
    vel, acc = m.axis_limits()
    assert vel[:3] == (1000.0, 1000.0, 1000.0) and acc[:3] == (20000.0, 20000.0, 20000.0)
    assert vel[3] == pytest.approx(572.9577951308232) and vel[4] == pytest.approx(math.degrees(18 / 1.8))
    assert acc[3] == pytest.approx(7639.437268410976) and acc[4] == pytest.approx(2578.3100780887044)
    assert (m.controller.planner, m.controller.period_s, m.blend_tol_mm) == ("linuxcnc-2.9", 0.001, 0.01)
    m = parse_machine_text(toml({"axes.x_acc_mm_s2": "5000", "axes.c_vel_deg_s": "90.0",
                                 "controller.period_s": "0.0005", "controller.blend_tol_mm": "0.004"}), "m.toml")
    vel, acc = m.axis_limits()
    assert (acc[0], acc[1], vel[4]) == (5000.0, 20000.0, 90.0)
    assert (m.controller.period_s, m.blend_tol_mm) == (0.0005, 0.004)


@pytest.mark.parametrize("preset", ["esamo-2545", "linuxcnc-5axiskins"])
def test_presets_state_the_default_axis_limits(preset):
    """Both presets write [axes] out, with the values SPEC 11's defaults give their motors."""
    m = load_machine(preset)
    assert m.axes.b_acc_deg_s2 is not None and m.axes.x_vel_mm_s == 1000.0
    given, default = m.axis_limits(), m.with_changes(axes=type(m.axes)()).axis_limits()
    assert list(given[0] + given[1]) == pytest.approx(list(default[0] + default[1]), rel=1e-15)
