"""The core: pure functions over numpy arrays (SPEC 2-4, 8; the paper's eq 1-22).

``kinematics`` (eq 1-11), ``energy`` (eq 12-22), ``solver`` (the two methods, compiled),
``program`` (a CL program to the solver's nodes and back), ``summary``, ``compare`` and the
sample loop ``demo``. Nothing here reads or writes files or imports the edges (io, nc,
report, cli); a machine is passed in as an object with the attributes of
:class:`laserpose.machine.Machine`.
"""
