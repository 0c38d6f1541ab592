"""Deep Advantage Updating (Tallec, Blier & Ollivier 2019) on CPU with PyTorch.

The trainer lives in :mod:`mcquad.dau.trainer` and needs torch (the
``train`` extra); this package itself imports no torch, so
``mcquad.policies.load`` never pulls it in.  :mod:`.envs` (NumPy only) holds the
task table and the batch of environments stepped together.

Entry points: :func:`mcquad.dau.trainer.train`,
:func:`mcquad.dau.trainer.export_npz`; the ``mcquad train-dau`` and
``mcquad export-policy`` commands wrap them.
"""
