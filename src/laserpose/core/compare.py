"""Both methods side by side: the paper's comparison table (section 5.2) and its per-contour rows."""

from __future__ import annotations

from laserpose.core.program import build_plan, choose, node_error, optimize, result_of
from laserpose.errors import InfeasibleError


def compare_rows(summaries: dict) -> list[list[str]]:
    """The comparison table: local, global and the reduction (paper's section 5.2)."""
    loc, glo = summaries.get("local"), summaries["global"]
    rows = [["", "local", "global", "reduction"]]
    spec = [("total energy [J]", "total_energy_j", "{:.3f}"), ("friction energy [J]", "friction_energy_j", "{:.3f}"),
            ("kinetic energy [J]", "kinetic_energy_j", "{:.3f}"), ("cycle time [s]", "cycle_time_s", "{:.3f}"),
            ("largest |dB| [deg]", "max_step_b_deg", "{:.3f}"), ("largest |dC| [deg]", "max_step_c_deg", "{:.3f}"),
            ("swings (|dC| > 90 deg)", "swings", "{:d}"), ("reconfigurations", "reconfigurations", "{:d}")]
    if "controller" in glo:     # SPEC 11: the same programs on the controller's planner, under the model's
        spec[4:4] = [("time on the controller [s]", ("controller", "time_s"), "{:.3f}"),
                     ("energy on the controller [J]", ("controller", "energy_j"), "{:.3f}")]

    def get(s, key):
        return s[key[0]][key[1]] if isinstance(key, tuple) else s[key]

    for label, key, fmt in spec:
        g = get(glo, key)
        if isinstance(loc, str):
            rows.append([label, loc if key == "total_energy_j" else "-", fmt.format(g), "n/a"])
            continue
        lv = get(loc, key)
        red = _reduction(lv, g, fmt)
        if red == "":
            red = "n/a" if key not in ("swings", "reconfigurations") else ""
        rows.append([label, fmt.format(lv), fmt.format(g), red])
    return rows


def _reduction(before, after, fmt: str) -> str:
    """``before`` to ``after`` as a reduction in %, or "" where ``before`` is no float or shows as
    zero in the table (a largest |dB| of 1e-15 deg made a reduction of -1.4e15 %)."""
    if not isinstance(before, float) or float(fmt.format(before)) == 0.0:
        return ""
    return f"{100.0 * (before - after) / before:.1f} %"


def cone_rows(plain: dict, cone: dict) -> list[list[str]]:
    """SPEC 12: ``global`` without and with the beam's cone: energy, C travel, peak omega_C, time."""
    rows = [["", "without cone", f"cone {cone['cone_deg']:g} deg", "reduction"]]
    spec = [("total energy [J]", "total_energy_j", "{:.3f}"), ("C travel [deg]", "c_travel_deg", "{:.3f}"),
            ("peak |omega_C| [deg/s]", "max_omega_c_deg_s", "{:.3f}"), ("cycle time [s]", "cycle_time_s", "{:.3f}"),
            ("reconfigurations", "reconfigurations", "{:d}"), ("largest beam tilt [deg]", "max_beam_tilt_deg", "{:.4f}")]
    for label, key, fmt in spec:
        a, b = plain[key], cone[key]
        red = _reduction(a, b, fmt) if key != "max_beam_tilt_deg" else ""
        rows.append([label, fmt.format(a), fmt.format(b), red])
    return rows


def without_cone(cl, machine, mode):
    """``global`` with the CL axes (``[cut] cone_deg`` 0), for the comparison with the cone."""
    from dataclasses import replace
    return optimize(cl, machine.with_changes(cut=replace(machine.cut, cone_deg=0.0)), "global", mode)


class Infeasible(str):
    """A method's place in the table where it has no sequence: ``"infeasible at line N"``, with
    ``message``, the error a run of that method alone gives (what stopped it, SPEC 10a)."""

    message: str

    def __new__(cls, short: str, message: str):
        self = super().__new__(cls, short)
        self.message = message
        return self


def run_both(cl, machine, mode):
    """Results of both methods; ``local`` may be an :class:`Infeasible` (a str) when it has no
    sequence."""
    plan = build_plan(cl, machine)
    results = {"global": optimize(cl, machine, "global", mode, plan=plan)}
    try:
        choice, pre = choose(plan, machine, "local", mode)
        results["local"] = result_of(cl, plan, machine, choice, "local", mode, pre)
    except InfeasibleError as exc:
        err = node_error(cl, plan, exc, not machine.cut.allow_swings, machine)
        results["local"] = Infeasible(f"infeasible at line {err.line}", str(err))
    return results


def contour_rows(summaries: dict) -> list[list[str]]:
    """Per-contour energies and swings of both methods, plus the rapid moves."""
    loc, glo = summaries.get("local"), summaries["global"]
    rows = [["contour", "points", "local [J]", "global [J]", "reduction", "swings local", "swings global"]]
    for k, gc in enumerate(glo["contours"]):
        if isinstance(loc, dict):
            lc = loc["contours"][k]
            red = (f"{100.0 * (lc['total_energy_j'] - gc['total_energy_j']) / lc['total_energy_j']:.1f} %"
                   if lc["total_energy_j"] != 0 else "n/a")
            rows.append([gc["label"], str(gc["points"]), f"{lc['total_energy_j']:.3f}",
                         f"{gc['total_energy_j']:.3f}", red, str(lc["swings"]), str(gc["swings"])])
        else:
            rows.append([gc["label"], str(gc["points"]), "-", f"{gc['total_energy_j']:.3f}", "n/a", "-",
                         str(gc["swings"])])
    lr = f"{loc['rapid_energy_j']:.3f}" if isinstance(loc, dict) else "-"
    rows.append(["rapid moves", "", lr, f"{glo['rapid_energy_j']:.3f}", "", "", ""])
    return rows
