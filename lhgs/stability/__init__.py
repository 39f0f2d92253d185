"""`lhgs stability`: a catalogue of stiff and extreme cases run through the real code paths, each
with a defined outcome (an exact result, a bounded error, a graceful fallback, or a clear error).

Data flows through: ``case`` (the Case and its Observation) -> ``render_cases``,
``geometry_cases``, ``capture_cases``, ``optimization_cases`` (the catalogue, by module) ->
``catalogue`` (run every case, the table as CSV and Markdown).
"""
