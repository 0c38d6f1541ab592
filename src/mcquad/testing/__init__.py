"""Testing helpers shipped with mcquad: slow reference implementations (:mod:`.reference`) and
small sweep spec files (:mod:`.specs`).

Importable by the test suite, the benchmarks and users alike (no path set-up), as
``numpy.testing`` is; pure Python over NumPy, it depends on no other part of mcquad.
"""
