"""Bundled trained models: ``mr-tgn-default/`` is the run folder ``mrtgn predict`` uses without
``--run`` (:func:`mrtgn.model.default_run`); :mod:`mrtgn.models.build_bundle` makes it from a run
folder and its evaluations."""
