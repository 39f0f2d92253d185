"""Evaluation: one scoring path for every method, from images and poses saved on disk.

``protocol`` runs it after training: ``predictions`` renders the test views (``test_views``
gives their starting corrections, ``refine`` the test-time pose and tone refinement), ``score``
scores them with the functions of ``metrics``, and ``curve`` records the test error against
training time during the run.
"""
