"""Where a pipeline runs: one rule for turning a device string into a ``torch.device``."""

from __future__ import annotations

import torch

from graspkit.core.errors import ConfigError


def resolve_device(spec: str, *, local_rank: int = 0, check_available: bool = True) -> torch.device:
    """``"auto"`` -> ``cuda:<local_rank>`` when CUDA is available, else CPU; ``"cuda"`` ->
    ``cuda:<local_rank>``; any other torch device string as given (``"cpu"``, ``"cuda:1"``, ``"mps"``).

    Args:
        spec: the configured device string.
        local_rank: the process's local rank (torchrun's ``LOCAL_RANK``) for ``auto`` / ``cuda``.
        check_available: refuse CUDA when it is not available (off to validate a config only).
    Raises:
        ConfigError: not a torch device string, or CUDA asked for but not available.
    """
    if not isinstance(spec, str):
        raise ConfigError(f"device: expected a string such as 'auto', 'cpu' or 'cuda:0', got {type(spec).__name__}")
    if spec == "auto":
        return torch.device(f"cuda:{local_rank}") if torch.cuda.is_available() else torch.device("cpu")
    try:
        device = torch.device(spec)
    except (RuntimeError, ValueError) as e:
        raise ConfigError(f"device: {spec!r} is not a torch device ({e})") from e
    if device.type == "cuda":
        if check_available and not torch.cuda.is_available():
            raise ConfigError(f"device: {spec!r} requested but CUDA is not available (use device=auto or cpu)")
        if device.index is None:
            device = torch.device(f"cuda:{local_rank}")
    return device


__all__ = ["resolve_device"]
