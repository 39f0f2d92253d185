"""Sweeps: a grid file expanded into runs, planned so that per-scene work is done once and runs
that differ only by no-ops on their scene are not launched, then executed locally or on Ray.

Data flows through: ``grid`` (parse a grid file into run specs: base, crossed grid, variants,
scenes, seeds) -> ``scenes`` (each scene spec to a capture folder, synthesized once) ->
``facts`` (what a scene has: exposure change, exact device poses, priors) -> ``plan`` (stable
run ids, duplicates dropped, reuse of runs whose differences are no-ops, resume status) ->
``executor`` (local processes or Ray tasks) -> ``sweep`` (the loop with progress and the index
``sweep.json`` that ``lhgs report`` reads).
"""
