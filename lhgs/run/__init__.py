"""A run directory that describes itself, and the file writes it is built on.

Data flow: ``atomic`` (whole-file writes through a temporary file and a rename; JSON that
refuses NaN; CSV rows appended under a fixed header) -> ``environment`` (git sha, versions,
device of the process) -> ``rundir.RunDir`` (config, overrides, environment, step log, curve,
results, and the ``DONE`` marker written last so a sweep can skip finished runs).
"""
