"""kernels.batch_loop: one source, a serial and a parallel copy, each cached on disk on its own."""

import json
import os
import subprocess
import sys
import textwrap

import numba
import numpy as np

from mcquad.quadrature.kernels import batch_loop

LOOP = textwrap.dedent("""
    import numba
    import numpy as np

    from mcquad.quadrature.kernels import batch_loop


    @batch_loop
    def sums(rewards, offsets):
        S = offsets.shape[0] - 1
        out = np.empty(S, np.float64)
        for s in numba.prange(S):
            out[s] = rewards[offsets[s]:offsets[s + 1]].sum()
        return out
""")

RUN = textwrap.dedent("""
    import json
    import numpy as np
    import loopmod

    r, o = np.arange(10.0), np.array([0, 4, 10])
    a, b = loopmod.sums.serial(r, o), loopmod.sums.parallel(r, o)
    hits = [sum(f.stats.cache_hits.values()) for f in (loopmod.sums.serial, loopmod.sums.parallel)]
    misses = [sum(f.stats.cache_misses.values()) for f in (loopmod.sums.serial, loopmod.sums.parallel)]
    print(json.dumps({"a": a.tolist(), "b": b.tolist(), "hits": hits, "misses": misses,
                      "parallel": bool(loopmod.sums.parallel.targetoptions.get("parallel"))}))
""")


def test_both_copies_compile_and_load_from_their_own_cache(tmp_path):
    (tmp_path / "loopmod.py").write_text(LOOP)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"),
           "PYTHONPATH": os.pathsep.join([str(tmp_path), *sys.path])}

    def run():
        out = subprocess.run([sys.executable, "-c", RUN], env=env, cwd=tmp_path, capture_output=True,
                             text=True, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])

    first, second = run(), run()
    assert first["a"] == first["b"] == [6.0, 39.0]
    assert first["misses"] == [1, 1] and first["hits"] == [0, 0]
    assert second["hits"] == [1, 1] and second["misses"] == [0, 0]  # neither overwrote the other
    assert first["parallel"]
    assert len(list((tmp_path / "cache").rglob("*.nbi"))) == 2


def test_call_picks_the_copy_and_both_agree_bitwise():
    @batch_loop
    def weighted(rewards, offsets, g):
        S = offsets.shape[0] - 1
        out = np.empty(S, np.float64)
        for s in numba.prange(S):
            acc = 0.0
            for i in range(offsets[s], offsets[s + 1]):
                acc += g ** (i - offsets[s]) * rewards[i]
            out[s] = acc
        return out

    rng = np.random.default_rng(0)
    r = rng.normal(size=5000)
    o = np.array([0, 100, 2500, 2501, 5000])
    want = np.array([sum(0.999 ** k * x for k, x in enumerate(r[a:b])) for a, b in zip(o[:-1], o[1:])])
    serial, parallel = weighted(r, o, 0.999), weighted(r, o, 0.999, parallel=True)
    np.testing.assert_array_equal(serial, parallel)
    np.testing.assert_allclose(serial, want, rtol=1e-12)
    assert weighted.__name__ == "weighted"
