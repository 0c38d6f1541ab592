"""Policies named by module:attr, file.py:attr, sb3: and onnx: specs; batched or single detection."""

import sys

import numpy as np
import pytest

from mcquad.errors import InvalidArgument
from mcquad.policies import load, resolve
from mcquad.policies.loaders import as_batched, load_attr

OBS = np.array([[0.1, -0.2, 0.3], [0.5, 0.4, -0.6]], np.float32)


@pytest.fixture
def policy_file(tmp_path):
    f = tmp_path / "my_policies.py"
    f.write_text(
        "import numpy as np\n"
        "def linear(obs, t=None):\n"
        "    return obs[..., :1] * 2.0\n"
        "def make_linear():\n"
        "    return linear\n"
        "class Greedy:\n"
        "    def __call__(self, obs, t=None):\n"
        "        return -obs[..., 2:3]\n"
        "NOT_CALLABLE = 3\n"
    )
    return f


def test_file_module_and_factory_specs(policy_file, monkeypatch):
    p = load(f"{policy_file}:linear")
    np.testing.assert_array_equal(p(OBS), OBS[:, :1] * 2)
    np.testing.assert_array_equal(load(f"{policy_file}:make_linear")(OBS), OBS[:, :1] * 2)  # a factory
    np.testing.assert_array_equal(load(f"{policy_file}:Greedy")(OBS), -OBS[:, 2:3])  # a class
    monkeypatch.syspath_prepend(str(policy_file.parent))
    np.testing.assert_array_equal(resolve("my_policies:linear")(OBS), OBS[:, :1] * 2)
    sys.modules.pop("my_policies", None)


@pytest.mark.parametrize(
    "spec, match",
    [
        ("{f}:nope", "no attribute 'nope'"),
        ("{f}:NOT_CALLABLE", "not a callable"),
        ("{d}/missing.py:linear", "no file"),
        ("no_such_module_xyz:policy", "cannot import module"),
        ("sb3:{d}/missing.zip", "no file"),
        ("onnx:{d}/missing.onnx", "no file"),
        ("onnx:{f}", "onnxruntime cannot load"),
        ("nope/x", "unknown policy"),
    ],
)
def test_bad_specs_say_what_is_wrong(spec, match, policy_file):
    with pytest.raises(InvalidArgument, match=match):
        load(spec.format(f=policy_file, d=policy_file.parent))


@pytest.mark.parametrize("scheme,module,package", [("sb3", "stable_baselines3", "stable-baselines3"),
                                                   ("onnx", "onnxruntime", "onnxruntime")])
def test_a_missing_extra_is_named_once_the_file_exists(scheme, module, package, policy_file, monkeypatch):
    monkeypatch.setitem(sys.modules, module, None)  # import fails as if the extra were not installed
    with pytest.raises(InvalidArgument, match=f"needs {package} .*mcquad\\[{scheme}\\]"):
        load(f"{scheme}:{policy_file}")


def test_load_attr_names_what_it_loads():
    with pytest.raises(InvalidArgument, match="^reward 'x': expected module:attr"):
        load_attr("x", "reward")


def test_batched_detection():
    calls = []

    def batched(obs, t=None):
        calls.append(obs.shape)
        return -obs[:, :1]

    def single(obs, t=None):  # one (3,) observation; on a batch it returns one action for two rows
        return np.array([obs[0] - obs[1]])

    def obs_only(obs):  # takes no time argument
        return -obs[:, :1]

    np.testing.assert_array_equal(as_batched(batched, OBS)(OBS, np.zeros(2)), -OBS[:, :1])
    assert calls[0] == (2, 3)
    want = np.stack([single(o) for o in OBS])
    np.testing.assert_array_equal(as_batched(single, OBS)(OBS, np.zeros(2)), want)
    np.testing.assert_array_equal(as_batched(obs_only, OBS)(OBS, np.zeros(2)), -OBS[:, :1])

    def flagged(obs, t=None):
        raise AssertionError("a policy marked batched = False is never probed with a batch")

    flagged.batched = False
    as_batched(flagged, OBS)


def test_onnx_policy_matches_its_graph(tmp_path):
    onnx = pytest.importorskip("onnx")
    pytest.importorskip("onnxruntime")
    from onnx import TensorProto, helper

    W = np.array([[1.0], [-2.0], [0.5]], np.float32)
    graph = helper.make_graph(
        [helper.make_node("MatMul", ["obs", "W"], ["act"])],
        "linear",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, [None, 3])],
        [helper.make_tensor_value_info("act", TensorProto.FLOAT, [None, 1])],
        [helper.make_tensor("W", TensorProto.FLOAT, [3, 1], W.ravel().tolist())],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.save(model, tmp_path / "p.onnx")
    p = load(f"onnx:{tmp_path / 'p.onnx'}")
    np.testing.assert_allclose(p(OBS), OBS @ W, rtol=1e-6)


def test_sb3_policy_is_the_models_deterministic_action(tmp_path):
    sb3 = pytest.importorskip("stable_baselines3")
    model = sb3.PPO("MlpPolicy", "Pendulum-v1", seed=0, device="cpu", n_steps=64, batch_size=64)
    model.save(tmp_path / "ppo.zip")
    p = load(f"sb3:{tmp_path / 'ppo.zip'}")
    want = model.predict(OBS, deterministic=True)[0]
    np.testing.assert_array_equal(p(OBS), want)
    (tmp_path / "bad.zip").write_bytes(b"not a zip")
    with pytest.raises(InvalidArgument, match="no Stable-Baselines3 algorithm loads it"):
        load(f"sb3:{tmp_path / 'bad.zip'}")


def test_fingerprint_follows_the_file_behind_each_spec_form(tmp_path, monkeypatch):
    from mcquad.policies import fingerprint

    py, model = tmp_path / "pol.py", tmp_path / "m.onnx"
    py.write_text("def act(obs, t=None):\n    return obs\n")
    model.write_bytes(b"graph v1")
    monkeypatch.syspath_prepend(str(tmp_path))
    specs = [f"{py}:act", "pol:act", f"onnx:{model}", f"sb3:{model}"]
    before = [fingerprint(s) for s in specs]
    assert all(before) and before[0] == before[1]  # the same file, named two ways
    py.write_text("def act(obs, t=None):\n    return -obs\n")
    model.write_bytes(b"graph v2")
    after = [fingerprint(s) for s in specs]
    assert all(a != b for a, b in zip(after, before))
    assert fingerprint("cartpole/drop") is None and fingerprint("no_such_module_xyz:act") is None
    assert fingerprint(f"{tmp_path / 'missing.py'}:act") is None


def test_an_edited_policy_file_is_loaded_afresh(tmp_path):
    py = tmp_path / "pol.py"
    py.write_text("def act(obs, t=None):\n    return obs * 0 + 1\n")
    assert load_attr(f"{py}:act")(np.zeros(2)).tolist() == [1, 1]
    py.write_text("def act(obs, t=None):\n    return obs * 0 + 2\n")
    assert load_attr(f"{py}:act")(np.zeros(2)).tolist() == [2, 2]
