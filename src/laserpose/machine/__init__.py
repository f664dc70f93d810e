"""The machine: its description (:class:`Machine`, :class:`NCSettings`), the TOML schema of SPEC
section 5 (:mod:`.schema`) and the built-in presets (``presets/*.toml``)."""

from laserpose.machine.schema import (
                                      DIALECTS,
                                      CutSettings,
                                      PRESETS,
                                      Machine,
                                      NCSettings,
                                      load_machine,
                                      parse_machine,
                                      parse_machine_text,
)

__all__ = ["CutSettings", "DIALECTS", "PRESETS", "Machine", "NCSettings", "load_machine", "parse_machine", "parse_machine_text"]
