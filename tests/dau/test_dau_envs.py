"""DAU without torch: the training envs, the batched paper-setting evaluator, the shipped weights,
and the train commands' message when torch is missing."""

import subprocess
import sys

import numpy as np
import pytest

from mcquad.dau.envs import make_gym_env

# Run with torch made unimportable (as on an install without the train extra).
NO_TORCH = """
import sys
class _NoTorch:
    def find_spec(self, name, path=None, target=None):
        if name == "torch" or name.startswith("torch."):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
sys.meta_path.insert(0, _NoTorch())
from mcquad.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("command", ["train-dau", "export-policy"])
def test_train_commands_without_torch_say_which_extra_to_install(tmp_path, command):
    ckpt = tmp_path / "last.pt"
    ckpt.write_bytes(b"")
    args = {"train-dau": ["train-dau", "Linear", "--out", str(tmp_path / "run")],
            "export-policy": ["export-policy", str(ckpt), "--name", "dau/Linear"]}[command]
    p = subprocess.run([sys.executable, "-c", NO_TORCH, *args], capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    assert p.stderr.count("\n") == 1 and "Traceback" not in p.stderr, p.stderr
    assert f"mcquad {command}: error:" in p.stderr and "pip install 'mcquad[train]'" in p.stderr
    assert not (tmp_path / "run").exists()


def test_shipped_policies_load_without_torch():
    code = ("import sys, numpy as np, mcquad.policies as P\n"
            "for n in [n for n in P.available() if n.startswith('dau/')]:\n"
            "    p = P.load(n); a = p(np.zeros((3, p.obs_dim)))\n"
            "    assert a.shape == (3, p.act_dim) and p.env_id.endswith('-v5'), n\n"
            "assert 'torch' not in sys.modules\n")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_train_envs_are_gymnasium_envs_autoreset_on_the_same_step():
    """The vector env equals n Gymnasium envs stepped one by one from seeds seed+i, each reset
    (without a seed) on the step its episode ends; next_obs is that episode's real last
    observation; time-limit truncation is reported apart from termination."""
    import dataclasses

    from mcquad.dau.envs import TrainEnvs, task

    pytest.importorskip("mujoco")

    t = dataclasses.replace(task("Hopper"), max_episode_seconds=0.4)  # 50 steps of 8 ms
    vec = TrainEnvs(t, 3, seed=5)
    ref = [make_gym_env("Hopper-v5", {}, 8, 50) for _ in range(3)]
    obs = np.stack([e.reset(seed=5 + i)[0] for i, e in enumerate(ref)])
    np.testing.assert_array_equal(vec.obs, obs)
    rng, seen = np.random.default_rng(0), np.zeros(2, int)
    for _ in range(200):
        a = rng.uniform(-1, 1, (3, 3))
        s2, r, te, tr, nxt = vec.step(a)
        for i, e in enumerate(ref):
            o, ri, tei, tri, _ = e.step(a[i])  # Hopper's action box is [-1, 1]
            np.testing.assert_array_equal(s2[i], o)
            assert (r[i], te[i], tr[i]) == (ri, tei, tri)
            np.testing.assert_array_equal(nxt[i], e.reset()[0] if tei or tri else o)
        seen += te.sum(), tr.sum()
    assert seen.min() > 0, seen  # both kinds of episode end happened
