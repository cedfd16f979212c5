"""Files written atomically and read without running code.

* :func:`atomic_write` / :func:`atomic_path`: a results file or checkpoint is written to a
  temporary file in the same folder, flushed and ``fsync``-ed, then renamed over the target
  (``os.replace``, atomic on POSIX and Windows): a kill at any point leaves either the old file
  or the new one, never a part of either.
* VecNormalize statistics in a pickle-free ``.npz`` (:func:`save_vecnormalize_stats`,
  :func:`load_vecnormalize_stats`, read with ``allow_pickle=False``): the running means,
  variances and counts, ``clip_obs``, ``clip_reward``, ``epsilon``, ``gamma`` and the
  ``norm_obs`` / ``norm_reward`` flags.
* :func:`load_sb3` loads a Stable-Baselines3 model zip WITHOUT unpickling anything: SB3 stores
  its tensors with ``torch.save`` (read back with ``weights_only=True``) and its other fields in
  a JSON file whose non-JSON entries (observation / action spaces, the policy class,
  schedules, buffers) are cloudpickled. Every such entry is replaced through SB3's
  ``custom_objects`` (the spaces rebuilt from the readable description SB3 writes beside the
  pickle, the policy class from the algorithm's aliases, schedules from the caller), so the
  pickled bytes are never decoded. An entry it cannot rebuild (a ``Dict`` space, a
  ``policy_kwargs`` holding classes, an unknown entry) is refused with a
  :class:`PickleRefused` naming it, unless the caller passes ``trust_pickle=True``.

**Security**: unpickling a file runs whatever code its author put in it (``__reduce__``).
``trust_pickle=True`` (``--trust-pickle`` on the command line) means "I know where this file
comes from": it is the only way a ``.pkl`` (an old ``vecnormalize.pkl``, a replay buffer) or
a pickled model entry is ever loaded.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import tempfile
import zipfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ._cli import UserError

__all__ = [
    "ObsNormalizer",
    "PickleRefused",
    "atomic_path",
    "atomic_write",
    "find_vecnormalize",
    "load_sb3",
    "load_vecnormalize_stats",
    "save_vecnormalize_stats",
    "stats_from_vecnormalize",
    "apply_stats",
    "zip_problem",
]

TRUST_PICKLE_HELP = (
    "allow loading pickle files (an old vecnormalize.pkl, a replay buffer, pickled entries of a "
    "model zip): unpickling RUNS CODE chosen by whoever wrote the file; use only for files you trust"
)


class PickleRefused(UserError):
    """Loading this file would unpickle it (run code from it) and trust_pickle was not given."""


# --- atomic writes ------------------------------------------------------------------------
@contextlib.contextmanager
def atomic_path(path: str | Path, suffix: str = "") -> Iterator[Path]:
    """A temporary path in the folder of ``path``; on a clean exit it is fsync-ed and renamed
    over ``path`` (and the folder fsync-ed); on an exception it is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix + ".tmp", dir=path.parent)
    os.close(fd)
    tmp_p = Path(tmp)
    try:
        yield tmp_p
        with open(tmp_p, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp_p, path)
        _fsync_dir(path.parent)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp_p.unlink()
        raise


def atomic_write(path: str | Path, data: str | bytes, encoding: str = "utf-8") -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        if isinstance(data, str):
            tmp.write_text(data, encoding=encoding, newline="")
        else:
            tmp.write_bytes(data)
    return path


def _fsync_dir(folder: Path) -> None:
    if os.name != "posix":  # pragma: no cover
        return
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


# --- VecNormalize statistics without pickle -----------------------------------------------
_FLAGS = ("norm_obs", "norm_reward")
_SCALARS = ("clip_obs", "clip_reward", "epsilon", "gamma")


def stats_from_vecnormalize(vn) -> dict[str, np.ndarray]:
    """The arrays of a VecNormalize's state (a Box observation space; Dict spaces by key)."""
    out: dict[str, np.ndarray] = {"format": np.array("rover-slip-vecnormalize-1")}
    rms = vn.obs_rms
    items = rms.items() if isinstance(rms, Mapping) else [("", rms)]
    for k, r in items:
        pre = f"obs_rms{'.' + k if k else ''}"
        out[f"{pre}.mean"] = np.asarray(r.mean, dtype=np.float64)
        out[f"{pre}.var"] = np.asarray(r.var, dtype=np.float64)
        out[f"{pre}.count"] = np.asarray(float(r.count))
    out["ret_rms.mean"] = np.asarray(vn.ret_rms.mean, dtype=np.float64)
    out["ret_rms.var"] = np.asarray(vn.ret_rms.var, dtype=np.float64)
    out["ret_rms.count"] = np.asarray(float(vn.ret_rms.count))
    for k in _FLAGS:
        out[k] = np.asarray(bool(getattr(vn, k)))
    for k in _SCALARS:
        out[k] = np.asarray(float(getattr(vn, k)))
    return out


def save_vecnormalize_stats(vn, path: str | Path) -> Path:
    """Save a VecNormalize's statistics to ``path`` (``.npz``, no pickle), atomically."""
    arrays = stats_from_vecnormalize(vn)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return atomic_write(path, buf.getvalue())


class ObsNormalizer:
    """VecNormalize's observation transform from saved statistics (no VecEnv needed):
    ``clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)``, the formula of
    ``VecNormalize._normalize_obs``."""

    def __init__(self, arrays: Mapping[str, np.ndarray], source: str = ""):
        self.source = source
        self.arrays = dict(arrays)
        self.norm_obs = bool(self.arrays["norm_obs"])
        self.clip_obs = float(self.arrays["clip_obs"])
        self.epsilon = float(self.arrays["epsilon"])

    def _one(self, obs, pre: str):
        mean, var = self.arrays[f"{pre}.mean"], self.arrays[f"{pre}.var"]
        return np.clip((obs - mean) / np.sqrt(var + self.epsilon), -self.clip_obs, self.clip_obs).astype(
            np.float32
        )

    def normalize_obs(self, obs):
        if not self.norm_obs:
            return obs
        if isinstance(obs, Mapping):
            a = self.arrays
            return {
                k: (self._one(v, f"obs_rms.{k}") if f"obs_rms.{k}.mean" in a else v) for k, v in obs.items()
            }
        return self._one(np.asarray(obs), "obs_rms")


def load_vecnormalize_stats(path: str | Path) -> ObsNormalizer:
    """Read a statistics ``.npz`` written by :func:`save_vecnormalize_stats` (no pickle)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise UserError(f"{path}: not a readable VecNormalize statistics file (.npz): {e}") from None
    need = ["norm_obs", "clip_obs", "epsilon"]
    missing = [k for k in need if k not in arrays]
    if missing or not any(k.startswith("obs_rms") for k in arrays):
        raise UserError(f"{path}: not a VecNormalize statistics file (missing {missing or ['obs_rms.*']})")
    return ObsNormalizer(arrays, str(path))


def apply_stats(vn, path: str | Path) -> None:
    """Load the statistics file ``path`` into the VecNormalize ``vn`` (resume of training)."""
    st = load_vecnormalize_stats(path)
    a = st.arrays
    rms = vn.obs_rms
    items = rms.items() if isinstance(rms, Mapping) else [("", rms)]
    for k, r in items:
        pre = f"obs_rms{'.' + k if k else ''}"
        if f"{pre}.mean" not in a or np.shape(a[f"{pre}.mean"]) != np.shape(r.mean):
            raise UserError(f"{path}: statistics {pre} do not match the observation space {np.shape(r.mean)}")
        r.mean, r.var, r.count = a[f"{pre}.mean"].copy(), a[f"{pre}.var"].copy(), float(a[f"{pre}.count"])
    vn.ret_rms.mean, vn.ret_rms.var = a["ret_rms.mean"].copy(), a["ret_rms.var"].copy()
    vn.ret_rms.count = float(a["ret_rms.count"])
    for k in _FLAGS:
        setattr(vn, k, bool(a[k]))
    for k in _SCALARS:
        setattr(vn, k, float(a[k]))


def find_vecnormalize(model: Path) -> tuple[Path | None, Path | None]:
    """(npz, pkl) statistics beside a model zip: ``vecnormalize.npz`` / ``<stem>_vecnormalize.npz``
    and the pickle equivalents (None where absent)."""
    model = Path(model)
    npz = pkl = None
    for stem in ("vecnormalize", f"{model.stem}_vecnormalize"):
        if npz is None and (model.parent / f"{stem}.npz").exists():
            npz = model.parent / f"{stem}.npz"
        if pkl is None and (model.parent / f"{stem}.pkl").exists():
            pkl = model.parent / f"{stem}.pkl"
    return npz, pkl


def load_pickled_vecnormalize(path: str | Path, trust_pickle: bool) -> ObsNormalizer:
    """A ``vecnormalize.pkl`` (SB3's own format): only with ``trust_pickle``."""
    path = Path(path)
    if not trust_pickle:
        raise PickleRefused(
            f"{path} is a pickle: loading it runs code from the file; pass --trust-pickle "
            "(trust_pickle=True) if you trust it, or convert it once with "
            "`python -m rover_slip_env.serialization --trust-pickle FILE.pkl`"
        )
    import pickle

    with open(path, "rb") as fh:
        vn = pickle.load(fh)  # trusted by the caller
    return ObsNormalizer(stats_from_vecnormalize(vn), str(path))


# --- SB3 model zips without unpickling ------------------------------------------------------
def zip_problem(path: str | Path) -> str | None:
    """Why the SB3 zip ``path`` cannot be loaded (None if it looks complete): not there, empty,
    not a zip, a corrupt member, or without its ``data`` / ``policy.pth``."""
    path = Path(path)
    if not path.exists():
        return "missing"
    if path.stat().st_size == 0:
        return "empty (0 bytes)"
    try:
        with zipfile.ZipFile(path) as z:
            bad = z.testzip()
            if bad is not None:
                return f"corrupt member {bad!r}"
            names = set(z.namelist())
            for need in ("data", "policy.pth"):
                if need not in names:
                    return f"no {need!r} inside"
            json.loads(z.read("data").decode())
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, UnicodeDecodeError) as e:
        return f"not a readable zip ({type(e).__name__}: {e})"
    return None


def read_zip_data(path: str | Path) -> dict[str, Any]:
    """The JSON ``data`` entry of an SB3 zip (plain JSON, nothing decoded)."""
    with zipfile.ZipFile(path) as z:
        return json.loads(z.read("data").decode())


def _array_from_repr(text: str, shape, dtype, where: str) -> np.ndarray:
    if not isinstance(text, str) or "..." in text:
        raise ValueError(f"{where}: bounds are not written out in full")
    vals = re.sub(r"[\[\]]", " ", text).split()
    a = np.array([float(v) for v in vals], dtype=np.float64)
    if a.size != int(np.prod(shape)):
        raise ValueError(f"{where}: {a.size} bounds for shape {shape}")
    return a.reshape(shape).astype(dtype)


def _space_from_json(d: Mapping[str, Any], where: str):
    from gymnasium import spaces

    t = d.get(":type:", "")
    if t.endswith("spaces.box.Box'>"):
        shape = tuple(int(x) for x in d["_shape"])
        dtype = np.dtype(d["dtype"])
        low = _array_from_repr(d["low"], shape, dtype, where)
        high = _array_from_repr(d["high"], shape, dtype, where)
        return spaces.Box(low=low, high=high, shape=shape, dtype=dtype)
    if t.endswith("spaces.discrete.Discrete'>"):
        return spaces.Discrete(int(d["n"]), start=int(d.get("start", 0)))
    raise ValueError(f"{where}: a {t} cannot be rebuilt without unpickling")


def _float_schedule(value):
    from stable_baselines3.common.utils import FloatSchedule

    return FloatSchedule(value)


def load_sb3(
    algo_cls,
    path: str | Path,
    trust_pickle: bool = False,
    custom_objects: Mapping[str, Any] | None = None,
    policy_kwargs: Mapping[str, Any] | None = None,
    **load_kwargs: Any,
):
    """``algo_cls.load(path, ...)`` with every pickled entry of the zip replaced (see the module
    docstring); ``custom_objects`` (e.g. the learning rate schedule of a resumed run) take
    precedence; ``policy_kwargs`` is used if the zip's own is pickled (classes inside).
    With ``trust_pickle`` SB3 decodes the entries it is not given, as ``algo_cls.load`` does."""
    path = Path(path)
    problem = zip_problem(path)
    if problem is not None:
        raise UserError(f"{path}: cannot load the model: {problem}")
    data = read_zip_data(path)
    given = dict(custom_objects or {})
    objs: dict[str, Any] = {}
    refused: list[str] = []
    for key, item in data.items():
        if key in given or not (isinstance(item, Mapping) and ":serialized:" in item):
            continue
        if key in ("observation_space", "action_space"):
            try:
                objs[key] = _space_from_json(item, f"{path} [{key}]")
            except (ValueError, KeyError) as e:
                refused.append(f"{key} ({e})")
        elif key == "policy_class":
            objs[key] = None  # set below, once the observation space is known
        elif key in ("learning_rate", "lr_schedule", "clip_range", "clip_range_vf"):
            objs[key] = _float_schedule(0.0) if key != "learning_rate" else 0.0
        elif key in (
            "_last_obs",
            "_last_episode_starts",
            "_last_original_obs",
            "ep_info_buffer",
            "ep_success_buffer",
            "rollout_buffer_class",
            "replay_buffer_class",
            "action_noise",
        ):
            objs[key] = None  # rebuilt by SB3 at the next learn() (or unused for prediction)
        elif key == "train_freq":
            objs[key] = (1, "step")  # SB3 converts it to TrainFreq (resume passes the run's own)
        elif key == "policy_kwargs" and (policy_kwargs is not None or _is_a2c_rmsprop(algo_cls, data)):
            pk = {}
            if _is_a2c_rmsprop(algo_cls, data):
                import torch as th

                # what A2C.__init__ adds with use_rms_prop (a class, hence the pickle)
                pk = {
                    "optimizer_class": th.optim.RMSprop,
                    "optimizer_kwargs": {"alpha": 0.99, "eps": 1e-5,
                                         "weight_decay": 0},
                }  # fmt: skip
            pk.update(dict(policy_kwargs or {}))
            objs[key] = pk
        else:
            refused.append(key)
    if refused and not trust_pickle:
        raise PickleRefused(
            f"{path}: loading it would unpickle {', '.join(refused)} (runs code from the file); "
            "pass --trust-pickle (trust_pickle=True) only if you trust this file"
        )
    if refused:
        for key in refused:
            objs.pop(key.split(" ")[0], None)
    if "policy_class" in objs:
        from gymnasium import spaces

        osp = given.get("observation_space", objs.get("observation_space"))
        alias = "MultiInputPolicy" if isinstance(osp, spaces.Dict) else "MlpPolicy"
        objs["policy_class"] = algo_cls.policy_aliases[alias]
    objs.update(given)
    try:
        return algo_cls.load(str(path), custom_objects=objs, **load_kwargs)
    except RuntimeError as e:  # e.g. a state dict that does not fit the rebuilt policy
        if trust_pickle:
            raise
        raise PickleRefused(
            f"{path}: the model could not be rebuilt without unpickling its entries ({str(e)[:200]}); "
            "pass --trust-pickle (trust_pickle=True) only if you trust this file"
        ) from None


def _is_a2c_rmsprop(algo_cls, data: Mapping[str, Any]) -> bool:
    """An A2C zip whose policy_kwargs are pickled: SB3's default use_rms_prop=True put the
    RMSprop class there (A2C keeps no use_rms_prop attribute; with it off they are plain JSON)."""
    return getattr(algo_cls, "__name__", "") == "A2C" and ":serialized:" in (data.get("policy_kwargs") or {})


def _convert_main(argv=None) -> int:  # pragma: no cover - a one-off conversion tool
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m rover_slip_env.serialization",
        description="Convert a trusted vecnormalize.pkl into the pickle-free vecnormalize.npz beside it.",
    )
    p.add_argument("pkl")
    p.add_argument("--trust-pickle", action="store_true", help=TRUST_PICKLE_HELP)
    a = p.parse_args(argv)
    from ._cli import run

    def go():
        st = load_pickled_vecnormalize(a.pkl, a.trust_pickle)
        out = Path(a.pkl).with_suffix(".npz")
        buf = io.BytesIO()
        np.savez(buf, **st.arrays)
        atomic_write(out, buf.getvalue())
        print(out)

    return run(p.prog, go)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(_convert_main())
