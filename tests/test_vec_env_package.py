"""The layout of :mod:`sb3_mprs.vec_env`: SuperSuit is imported only by the path that needs it, the
public names are where users import them, and both backends share one base.

The VecEnv conventions themselves are tested in ``tests/test_vec_env.py`` and the backends' equality in
``tests/test_batched_vec_env.py``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(code: str) -> dict:
    """Run ``code`` in a fresh interpreter (so ``sys.modules`` starts empty); it prints one JSON object."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, env=env, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_default_backend_never_imports_supersuit() -> None:
    out = _run(
        """
        import json, sys

        def loaded():
            return sorted(m for m in sys.modules if m.split(".")[0] == "supersuit")

        import sb3_mprs.vec_env
        from sb3_mprs import make_vec_env
        from sb3_mprs.batched_vec_env import UAVSearchVecEnv
        after_import = loaded()
        venv = make_vec_env("2v3", n_envs=2, seed=0)
        venv.reset()
        venv.step([0] * venv.num_envs)
        venv.close()
        after_default = loaded()
        dir(sb3_mprs.vec_env)
        after_dir = loaded()
        make_vec_env("2v3", n_envs=1, backend="supersuit").close()
        after_supersuit = loaded()
        print(json.dumps([after_import, after_default, after_dir, after_supersuit]))
        """
    )
    after_import, after_default, after_dir, after_supersuit = out
    assert after_import == after_default == after_dir == []
    assert "supersuit" in after_supersuit


def test_pettingzoo_names_import_supersuit_on_first_use() -> None:
    out = _run(
        """
        import json, sys
        import sb3_mprs.vec_env as vec_env

        before = "supersuit" in sys.modules
        cls = vec_env.PettingZooVecEnv
        print(json.dumps([before, "supersuit" in sys.modules, cls.__module__]))
        """
    )
    assert out == [False, True, "sb3_mprs.vec_env.supersuit"]


def test_default_backend_runs_without_supersuit_installed() -> None:
    """With SuperSuit unimportable, the default backend works and the SuperSuit path says what to install."""
    out = _run(
        """
        import json, sys

        class NoSuperSuit:
            def find_spec(self, name, path=None, target=None):
                if name.partition(".")[0] == "supersuit":
                    raise ModuleNotFoundError(f"No module named {name!r}", name=name)
                return None

        sys.meta_path.insert(0, NoSuperSuit())
        from sb3_mprs import MPRSPPO, make_vec_env

        venv = make_vec_env("2v3", n_envs=2, seed=0)
        MPRSPPO("MlpPolicy", venv, n_steps=8, batch_size=16, n_epochs=1, seed=0).learn(16)
        errors = []
        for attempt in (
            lambda: make_vec_env("2v3", n_envs=1, backend="supersuit"),
            lambda: __import__("sb3_mprs.vec_env", fromlist=["pettingzoo_to_vec_env"]).pettingzoo_to_vec_env,
        ):
            try:
                attempt()
            except ImportError as err:
                errors.append(str(err))
        print(json.dumps(errors))
        """
    )
    assert len(out) == 2
    for message in out:
        assert "pip install 'supersuit" in message and "backend='batched'" in message, message


def test_public_names_are_where_users_import_them() -> None:
    import sb3_mprs
    import sb3_mprs.batched_vec_env
    import sb3_mprs.vec_env
    from sb3_mprs.vec_env import base, batched, supersuit

    assert sb3_mprs.make_vec_env is sb3_mprs.vec_env.make_vec_env
    assert sb3_mprs.batched_vec_env.UAVSearchVecEnv is sb3_mprs.vec_env.UAVSearchVecEnv is batched.UAVSearchVecEnv
    assert sb3_mprs.vec_env.PettingZooVecEnv is supersuit.PettingZooVecEnv
    assert sb3_mprs.vec_env.pettingzoo_to_vec_env is supersuit.pettingzoo_to_vec_env
    for name in sb3_mprs.vec_env.__all__:
        assert hasattr(sb3_mprs.vec_env, name) and name in dir(sb3_mprs.vec_env), name
    assert issubclass(batched.UAVSearchVecEnv, base.SlotVecEnv)
    assert issubclass(supersuit.PettingZooVecEnv, base.SlotVecEnv)
    with pytest.raises(AttributeError, match="no attribute 'PettingZoo'"):
        _ = sb3_mprs.vec_env.PettingZoo  # type: ignore[attr-defined]


@pytest.mark.parametrize("backend", ["batched", "supersuit"])
def test_slot_layout_is_copy_times_n_agents_plus_agent(backend: str) -> None:
    from sb3_mprs.vec_env import make_vec_env

    venv = make_vec_env("2v3", n_envs=3, seed=0, backend=backend)
    assert venv.copy_slots([2, 0]).tolist() == [4, 5, 0, 1]
    assert [venv.copy_index(k) for k in range(venv.num_envs)] == [0, 0, 1, 1, 2, 2]
    np.testing.assert_array_equal(venv.seed(10), [10, 10, 11, 11, 12, 12])
    venv.close()
