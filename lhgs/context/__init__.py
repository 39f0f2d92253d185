"""The small interfaces between the trainer and the modules it calls, one layer below both.

``setup``      ``SetupContext``: what a module is set up from once per run;
``step``       ``StepContext`` and ``Priors``: what every hook receives once per step;
``cameras``    ``Cameras``: pinhole cameras of a set of frames;
``render``     ``Needs``, ``Render`` and the render call (``render_views``, ``RenderCall``);
``correction`` the protocol that pose and tone modules share (a per-frame correction);
``clock``      the paper's 30k-step schedule mapped onto a run's length;
``decaying_adam`` the optimiser of the per-frame corrections.

The trainer (``lhgs.train``), the slot packages and the evaluation import from here; nothing
here imports any of them.
"""
