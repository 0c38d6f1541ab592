"""Deep Advantage Updating (Tallec, Blier & Ollivier 2019) on CPU with PyTorch.

:mod:`.trainer` needs torch (the ``train`` extra); this package itself, its
task table and training envs (:mod:`.envs`, Gymnasium's vector API) and the
paper-setting evaluator (:mod:`.evaluate`, NumPy + MuJoCo) import no torch.
Nothing in :mod:`mcquad.policies` imports this package: shipped policies are
the ``.npz`` files :func:`.trainer.export_npz` writes.

Entry points: :func:`mcquad.dau.trainer.train`,
:func:`mcquad.dau.trainer.export_npz`; the ``mcquad train-dau`` and
``mcquad export-policy`` commands wrap them.
"""
