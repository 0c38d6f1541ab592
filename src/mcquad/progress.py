"""Progress bars: one home for how mcquad shows long work (tqdm, off with ``--quiet``)."""

from __future__ import annotations


def progress_bar(total: int, desc: str, enabled: bool = True, **kwargs):
    """A tqdm bar of ``total`` items named ``desc``; ``enabled=False`` gives a silent one.

    The bar is not left on screen after it closes; ``kwargs`` go to tqdm (e.g. ``unit``).
    """
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, disable=not enabled, leave=False, dynamic_ncols=True, **kwargs)
