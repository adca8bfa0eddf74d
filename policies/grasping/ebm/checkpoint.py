"""Checkpoints of the grasp energy model: a state dict plus its network config, loaded with ``weights_only=True``.

A file that is not a checkpoint, lacks keys, or was made for another network size is a ValueError that
names the file and says what was expected.
"""
from __future__ import annotations

import hashlib
import os
import pickle
import zipfile
from pathlib import Path

import torch

from activegrasp_env.files import atomic_path

FORMAT = "activegrasp-ebm-1"


def file_sha256(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes (a checkpoint's identity in run metadata and benchmark records)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def save_checkpoint(path: str | os.PathLike, model: torch.nn.Module, network_config: dict, step: int, **extra) -> None:
    """Write atomically (temp file, then rename)."""
    with atomic_path(path) as tmp:
        torch.save({"format": FORMAT, "model": model.state_dict(), "network_config": dict(network_config),
                    "step": int(step), **extra}, tmp)


def read_checkpoint(path: str | os.PathLike) -> dict:
    """The checkpoint's dict; ValueError naming the file if it is not one of ours."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path}: not a checkpoint file (a PyTorch checkpoint is a zip archive and this file is not: "
                         "corrupt, truncated or of another format)")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        raise ValueError(f"{path}: a PyTorch file holding objects other than tensors and plain containers, so not an "
                         "ActiveGrasp checkpoint (ours hold only weights and settings); it was not loaded") from None
    except Exception as e:  # torch raises several types for corrupt archives
        first = str(e).splitlines()[0] if str(e) else ""
        raise ValueError(f"{path}: not a readable checkpoint ({type(e).__name__}: {first})") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        got = state.get("format") if isinstance(state, dict) else type(state).__name__
        raise ValueError(f"{path}: expected an ActiveGrasp EBM checkpoint (format {FORMAT!r}), got {got!r}")
    for key in ("model", "network_config", "step"):
        if key not in state:
            raise ValueError(f"{path}: checkpoint lacks {key!r}")
    return state


def load_checkpoint(path: str | os.PathLike, model: torch.nn.Module, expect_config: dict | None = None) -> dict:
    """Load weights into ``model``; ValueError if the file's network config or tensors do not match it."""
    state = read_checkpoint(path)
    if expect_config is not None and dict(state["network_config"]) != dict(expect_config):
        raise ValueError(f"{path}: made for network {state['network_config']}, but this model is {expect_config}")
    try:
        model.load_state_dict(state["model"])
    except RuntimeError as e:
        raise ValueError(f"{path}: weights do not fit the model ({e})") from e
    return state
