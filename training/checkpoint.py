"""Loading checkpoints without running code from them.

An SB3 ``.zip`` holds ``data`` (JSON whose non-JSON entries are cloudpickled Python objects),
``policy.pth`` and the optimisers' ``*.pth`` (tensors), ``pytorch_variables.pth``,
``_stable_baselines3_version`` and ``system_info.txt``. ``PPO.load`` unpickles ``data``, and
unpickling runs whatever the file's author put there. This module never unpickles anything:

* From ``data`` it reads the plain JSON fields only. The policy class is read from its pickle's
  opcodes without executing them (it must be a bare reference to one of :data:`POLICY_CLASSES`);
  the policy's keyword arguments from the JSON copies SB3 writes next to the pickle (each key
  one of :data:`POLICY_KWARGS`, each class one of :data:`KWARG_CLASSES`); the spaces from their
  JSON ``_shape``, ``dtype``, ``low`` and ``high``.
* The policy is rebuilt from those known classes and arguments, and the ``*.pth`` tensors are
  loaded with ``torch.load(..., weights_only=True)``, which reads tensors and plain containers
  only.

A checkpoint that needs anything else is refused with a :class:`CheckpointError` naming the file
and what was refused; ``trust=True`` (``--trust-checkpoint`` on the command line) loads it with
SB3's own loader instead, which runs the file's pickled code. RLlib checkpoints are pickled
through and through, so they load only with ``trust=True``.
"""

from __future__ import annotations

import base64
import binascii
import importlib
import io
import json
import pickletools
import zipfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import torch

from training.threads import check_threads

TRUST_FLAG = "--trust-checkpoint"
"""The command-line opt-in that loads a checkpoint with its pickled code."""
DATA_ENTRY = "data"
POLICY_ENTRY = "policy.pth"
VARIABLES_ENTRY = "pytorch_variables.pth"
POLICY_CLASSES: dict[str, tuple[str, ...]] = {
    "ppo": (
        "training.policy.SettlingPolicy",
        "training.critic.CentralCriticPolicy",
        "stable_baselines3.common.policies.ActorCriticPolicy",
    ),
    "sac": ("stable_baselines3.sac.policies.SACPolicy",),
}
"""Policy classes a checkpoint of each algorithm may name (import paths), the project's own."""
KWARG_CLASSES: dict[str, tuple[str, ...]] = {
    "activation_fn": ("torch.nn.modules.activation.ReLU", "torch.nn.modules.activation.Tanh"),
    "features_extractor_class": (
        "training.policy.NeighbourhoodExtractor",
        "training.policy.LocalNeighbourhoodExtractor",
        "training.critic.ActorCriticExtractor",
        "stable_baselines3.common.torch_layers.FlattenExtractor",
    ),
    "optimizer_class": ("torch.optim.adam.Adam",),
}
"""Policy keyword arguments that are classes, and the classes each may name."""
POLICY_KWARGS: dict[str, tuple[type, ...]] = {
    "features_extractor_kwargs": (dict,),
    "optimizer_kwargs": (dict,),
    "share_features_extractor": (bool,),
    "net_arch": (dict, list),
    "log_std_init": (float, int),
    "deadband": (float, int),
    "action_head": (str,),
    "ortho_init": (bool,),
    "normalize_images": (bool,),
    "use_sde": (bool,),
    "use_expln": (bool,),
    "full_std": (bool,),
    "squash_output": (bool,),
    "clip_mean": (float, int),
    "n_critics": (int,),
}
"""Plain policy keyword arguments and their JSON types (besides :data:`KWARG_CLASSES`)."""
COUNTERS: tuple[str, ...] = ("num_timesteps", "_n_updates", "_episode_num")
"""Plain ints a resumed run takes from the checkpoint."""
_CLASS_REPR_PREFIX, _CLASS_REPR_SUFFIX = "<class '", "'>"
_STRING_OPCODES = {"SHORT_BINUNICODE", "BINUNICODE", "UNICODE", "SHORT_BINSTRING", "BINSTRING"}
_MEMO_OPCODES = {"MEMOIZE", "BINPUT", "LONG_BINPUT", "PUT"}


class CheckpointError(ValueError):
    """A checkpoint that cannot be loaded safely (or at all); the message is one line."""


@dataclass(frozen=True)
class PolicySpec:
    """What a checkpoint says about its policy, read without unpickling.

    Attributes:
        policy_class: import path of the policy class (one of :data:`POLICY_CLASSES`).
        policy_kwargs: its keyword arguments, classes as import paths.
        obs_shape: the observation space's shape.
        action_low, action_high: the action box's bounds.
        use_sde: SB3's state-dependent exploration flag.
        learning_rate: the constant learning rate, or None if it was a schedule.
        counters: :data:`COUNTERS` found in ``data``.
    """

    policy_class: str
    policy_kwargs: dict[str, Any]
    obs_shape: tuple[int, ...]
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]
    use_sde: bool
    learning_rate: float | None
    counters: dict[str, int]


def _refuse(path: Path, what: str) -> CheckpointError:
    return CheckpointError(
        f"checkpoint {str(path)!r}: {what}; refused, since loading it would run code from the "
        f"file (pass {TRUST_FLAG} only for a checkpoint you trust)"
    )


def _broken(path: Path, what: str) -> CheckpointError:
    return CheckpointError(f"checkpoint {str(path)!r} is not a readable SB3 checkpoint: {what}")


def _open(path: str | Path) -> tuple[Path, zipfile.ZipFile]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {str(path)!r}")
    try:
        return path, zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise _broken(path, f"not a zip file ({exc})") from None


def _read(path: Path, archive: zipfile.ZipFile, name: str) -> bytes:
    try:
        return archive.read(name)
    except KeyError:
        raise _broken(path, f"no {name!r} entry") from None
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise _broken(path, f"its {name!r} entry is damaged ({exc})") from None


def global_reference(payload: bytes) -> str | None:
    """``module.name`` if ``payload`` is a pickle of one bare global (a class), else None.

    Reads the opcodes with :func:`pickletools.genops`, which decodes and executes nothing.
    """
    strings: list[str] = []
    found: str | None = None
    try:
        for op, arg, _ in pickletools.genops(payload):
            name = op.name
            if name in ("PROTO", "FRAME") or name in _MEMO_OPCODES:
                continue
            if name in _STRING_OPCODES and found is None:
                strings.append(str(arg))
            elif name == "STACK_GLOBAL" and found is None and len(strings) == 2:
                found = ".".join(strings)
            elif name == "GLOBAL" and found is None and not strings:
                found = str(arg).replace(" ", ".")
            elif name == "STOP":
                return found
            else:
                return None
    except (ValueError, EOFError, IndexError, UnicodeDecodeError):
        return None
    return None


def _class_repr(value: Any) -> str | None:
    """The import path in ``"<class 'a.b.C'>"`` (SB3's JSON copy of a class), else None."""
    if (
        isinstance(value, str)
        and value.startswith(_CLASS_REPR_PREFIX)
        and value.endswith(_CLASS_REPR_SUFFIX)
    ):
        return value[len(_CLASS_REPR_PREFIX) : -len(_CLASS_REPR_SUFFIX)]
    return None


def _plain(value: Any) -> bool:
    """True for JSON values made of numbers, bools, strings, None, lists and string-keyed dicts."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return True
    if isinstance(value, list):
        return all(_plain(v) for v in value)
    if isinstance(value, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in value.items())
    return False


def _policy_kwargs(path: Path, entry: Any) -> dict[str, Any]:
    if entry is None:
        return {}
    if isinstance(entry, dict) and ":serialized:" not in entry:
        items = entry
    elif isinstance(entry, dict) and entry.get(":type:") == "<class 'dict'>":
        items = {k: v for k, v in entry.items() if k not in (":type:", ":serialized:")}
    else:
        raise _refuse(path, "policy_kwargs is a pickled object, not a dict")
    out: dict[str, Any] = {}
    for key, value in items.items():
        if key in KWARG_CLASSES:
            name = _class_repr(value)
            if name not in KWARG_CLASSES[key]:
                raise _refuse(path, f"policy_kwargs[{key!r}] = {value!r} is not a known class")
            out[key] = name
        elif key in POLICY_KWARGS:
            types = POLICY_KWARGS[key]
            if not isinstance(value, types) or (
                isinstance(value, bool) and bool not in types
            ) or not _plain(value):
                raise _refuse(path, f"policy_kwargs[{key!r}] = {value!r} is not a plain value")
            out[key] = value
        else:
            raise _refuse(path, f"policy_kwargs[{key!r}] is not a known setting")
    return out


def _box(path: Path, data: Mapping[str, Any], key: str) -> tuple[tuple[int, ...], Any, Any]:
    entry = data.get(key)
    if not isinstance(entry, dict) or entry.get(":type:") != "<class 'gymnasium.spaces.box.Box'>":
        raise _refuse(path, f"{key} is not a gymnasium Box")
    shape = entry.get("_shape")
    if not isinstance(shape, list) or not all(
        isinstance(s, int) and not isinstance(s, bool) and s >= 1 for s in shape
    ):
        raise _broken(path, f"{key} has no shape")
    if entry.get("dtype") != "float32":
        raise _refuse(path, f"{key} has dtype {entry.get('dtype')!r}, not float32")
    return tuple(shape), entry.get("low"), entry.get("high")


def _bounds(path: Path, text: Any, size: int) -> tuple[float, ...]:
    """A small Box bound from its repr (``'[-1. -1.]'``)."""
    try:
        if not isinstance(text, str) or "..." in text:
            raise ValueError(text)
        values = tuple(float(v) for v in text.strip().strip("[]").split())
    except ValueError:
        raise _broken(path, f"action bounds {text!r} are not a list of numbers") from None
    if len(values) != size:
        raise _broken(path, f"action bounds {text!r} do not have {size} entries")
    return values


def read_spec(path: str | Path, algo: str) -> PolicySpec:
    """The :class:`PolicySpec` of an SB3 checkpoint of ``algo``, read without unpickling.

    Raises:
        FileNotFoundError: no file at ``path``.
        CheckpointError: the file is no SB3 checkpoint, is damaged, or needs code to load.
    """
    if algo not in POLICY_CLASSES:
        raise ValueError(f"algo must be one of {sorted(POLICY_CLASSES)}, got {algo!r}")
    path, archive = _open(path)
    with archive:
        raw = _read(path, archive, DATA_ENTRY)
        if POLICY_ENTRY not in archive.namelist():
            raise _broken(path, f"no {POLICY_ENTRY!r} entry")
    try:
        data = json.loads(raw)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise _broken(path, f"its {DATA_ENTRY!r} entry is not JSON ({exc})") from None
    if not isinstance(data, dict):
        raise _broken(path, f"its {DATA_ENTRY!r} entry is not a JSON object")
    entry = data.get("policy_class")
    try:
        payload = base64.b64decode(entry[":serialized:"], validate=True)
    except (TypeError, KeyError, binascii.Error):
        raise _broken(path, "policy_class is missing") from None
    policy_class = global_reference(payload)
    if policy_class is None:
        raise _refuse(path, "policy_class is a pickled object, not a class reference")
    if policy_class not in POLICY_CLASSES[algo]:
        others = [a for a, names in POLICY_CLASSES.items() if policy_class in names]
        if others:
            raise CheckpointError(
                f"checkpoint {str(path)!r} holds a {others[0]} policy ({policy_class}), not a "
                f"{algo} one: load it as {others[0]}:PATH"
            )
        raise _refuse(path, f"policy class {policy_class} is not a known {algo} policy")
    kwargs = _policy_kwargs(path, data.get("policy_kwargs"))
    obs_shape, _, _ = _box(path, data, "observation_space")
    action_shape, low, high = _box(path, data, "action_space")
    if len(action_shape) != 1:
        raise _broken(path, f"action space of shape {action_shape} is not a vector")
    use_sde = data.get("use_sde", False)
    rate = data.get("learning_rate")
    counters = {
        k: data[k] for k in COUNTERS if isinstance(data.get(k), int) and data[k] >= 0
    }
    return PolicySpec(
        policy_class=policy_class,
        policy_kwargs=kwargs,
        obs_shape=obs_shape,
        action_low=_bounds(path, low, action_shape[0]),
        action_high=_bounds(path, high, action_shape[0]),
        use_sde=use_sde if isinstance(use_sde, bool) else False,
        learning_rate=float(rate) if isinstance(rate, (int, float)) else None,
        counters=counters,
    )


def import_path(name: str) -> Any:
    """The object at the import path ``name`` (only paths from this module's known lists)."""
    module, _, attr = name.rpartition(".")
    return getattr(importlib.import_module(module), attr)


def build_policy(spec: PolicySpec) -> Any:
    """A fresh policy of ``spec``'s known class and arguments (untrained weights)."""
    kwargs = dict(spec.policy_kwargs)
    for key in KWARG_CLASSES:
        if key in kwargs:
            kwargs[key] = import_path(kwargs[key])
    kwargs.setdefault("use_sde", spec.use_sde)
    observation_space = gymnasium.spaces.Box(-np.inf, np.inf, spec.obs_shape, np.float32)
    action_space = gymnasium.spaces.Box(
        np.asarray(spec.action_low, np.float32), np.asarray(spec.action_high, np.float32)
    )
    rate = spec.learning_rate or 0.0
    return import_path(spec.policy_class)(
        observation_space, action_space, lambda _: rate, **kwargs
    )


def _tensors(path: Path, archive: zipfile.ZipFile, name: str) -> Any:
    try:
        return torch.load(
            io.BytesIO(_read(path, archive, name)), map_location="cpu", weights_only=True
        )
    except CheckpointError:
        raise
    except Exception as exc:  # noqa: BLE001 - torch raises many kinds; each is one refusal
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CheckpointError(
            f"checkpoint {str(path)!r}: {name} holds more than tensors or is damaged ({first})"
        ) from None


def check_checkpoint(path: str | Path, algo: str) -> PolicySpec:
    """:func:`read_spec`, and every ``*.pth`` entry read as tensors: a damaged or unsafe file is
    refused here, before a run (``train --resume`` checks this way before any work)."""
    spec = read_spec(path, algo)
    path, archive = _open(path)
    with archive:
        for name in archive.namelist():
            if name.endswith(".pth"):
                _tensors(path, archive, name)
    return spec


def load_policy(path: str | Path, algo: str = "ppo") -> Any:
    """The trained SB3 policy of the checkpoint at ``path``, loaded without running its code.

    Raises:
        FileNotFoundError: no file at ``path``.
        CheckpointError: as :func:`read_spec`, or the weights do not fit the described network.
    """
    spec = read_spec(path, algo)
    try:
        policy = build_policy(spec)
    except (ValueError, TypeError) as exc:
        raise CheckpointError(
            f"checkpoint {str(path)!r}: its settings build no network ({exc})"
        ) from None
    path, archive = _open(path)
    with archive:
        state = _tensors(path, archive, POLICY_ENTRY)
    _load_state(path, policy, state, POLICY_ENTRY)
    policy.set_training_mode(False)
    return policy


def _load_state(path: Path, module: Any, state: Any, name: str) -> None:
    try:
        module.load_state_dict(state)
    except (RuntimeError, TypeError, ValueError, KeyError, AttributeError) as exc:
        first = str(exc).strip().splitlines()[0]
        raise CheckpointError(
            f"checkpoint {str(path)!r}: {name} does not fit the network its settings describe "
            f"({first})"
        ) from None


def _comparable(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """Policy kwargs with classes as import paths and tuples as lists (JSON's view)."""
    out = {}
    for key, value in kwargs.items():
        if isinstance(value, type):
            value = f"{value.__module__}.{value.__qualname__}"
        out[key] = json.loads(json.dumps(value, default=str))
    return out


def load_training_state(model: Any, path: str | Path, algo: str) -> int:
    """Load a checkpoint's weights, optimiser states and counters into a freshly built model.

    The model (built from the run's own arguments) must have the checkpoint's policy class and
    keyword arguments: a checkpoint of another network is refused, naming what differs.

    Returns:
        The checkpoint's timestep count.
    """
    spec = read_spec(path, algo)
    path = Path(path)
    own = type(model.policy)
    own_name = f"{own.__module__}.{own.__qualname__}"
    if own_name != spec.policy_class:
        raise CheckpointError(
            f"checkpoint {str(path)!r} holds a {spec.policy_class}, but these arguments build a "
            f"{own_name}; resume with the run's own arguments"
        )
    mine = _comparable(model.policy_kwargs)
    differ = sorted(
        k for k in set(mine) | set(spec.policy_kwargs)
        if k != "use_sde" and mine.get(k) != spec.policy_kwargs.get(k)
    )
    if differ:
        detail = ", ".join(
            f"{k}={spec.policy_kwargs.get(k)!r} there, {mine.get(k)!r} here" for k in differ
        )
        raise CheckpointError(
            f"checkpoint {str(path)!r} was trained with other policy settings ({detail}); "
            "resume with the run's own arguments"
        )
    state_names, variable_names = model._get_torch_save_params()
    path, archive = _open(path)
    with archive:
        names = archive.namelist()
        params = {}
        for name in state_names:
            entry = f"{name}.pth"
            if entry not in names:
                raise _broken(path, f"no {entry!r} entry (needed to resume)")
            params[name] = _tensors(path, archive, entry)
        variables = _tensors(path, archive, VARIABLES_ENTRY) if variable_names else {}
    for name in state_names:
        target = model.policy if name == "policy" else _attribute(model, name)
        _load_state(path, target, params[name], f"{name}.pth")
    for name in variable_names:
        value = variables.get(name) if isinstance(variables, dict) else None
        if not isinstance(value, torch.Tensor):
            raise _broken(path, f"{VARIABLES_ENTRY} has no tensor {name!r}")
        with torch.no_grad():
            _attribute(model, name).data.copy_(value.to(model.device))
    for key, value in spec.counters.items():
        setattr(model, key, value)
    return int(model.num_timesteps)


def _attribute(obj: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


def refuse_rllib_checkpoint(path: str | Path) -> None:
    """Raise the refusal of an RLlib checkpoint (its module state and config are pickles)."""
    raise CheckpointError(
        f"checkpoint {str(path)!r}: RLlib checkpoints store pickled Python objects, and loading "
        f"one runs code from the folder; refused (pass {TRUST_FLAG} only for a checkpoint you "
        "trust, such as one you trained)"
    )


@contextmanager
def inference_threads(threads: int | None) -> Iterator[None]:
    """Run the block with ``threads`` torch intra-op threads, then restore the caller's count;
    ``None`` leaves torch's setting alone."""
    if check_threads(threads) is None:
        yield
        return
    before = torch.get_num_threads()
    if before != threads:
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        if before != threads:
            torch.set_num_threads(before)
