"""The bytes of an episode's state: what ``get_state`` writes and ``set_state`` reads.

The core is deterministic, so an episode's state is what determines it: the scene (its
name, the soil and overrides it was made with, and a digest of the resolved scene), the
terrain seed of the last reset and the actions since then. Restoring resets with the seed
and replays the actions in Rust (``Sim.replay``), which costs a reset and the steps the
episode has taken so far (21 ms after 250 steps of SoilDoze-v0, 8 ms on SoilDozeBlade-v0,
far more with particles) and gives the original state bit for bit;
the state itself is small (8 bytes per action value a step: 16 on the lanes, 32 on
SoilDozeLevel-v0, plus a JSON header). The env's random
stream for later resets travels with it.

Layout: :data:`MAGIC`, then the version and the header's length as two little-endian
uint32, then the header (UTF-8 JSON), then the actions as little-endian float64 rows of the
header's ``action_len`` values (2 when it has none).
"""

from __future__ import annotations

import hashlib
import json
import struct
from typing import Any

import numpy as np
from numpy.typing import NDArray

from soildoze._core import InvalidArgument, Sim, __version__

#: Every state starts with these bytes.
MAGIC = b"SOILDOZE-STATE\n"
#: The layout version this package writes and reads.
STATE_VERSION = 1
_PREFIX = struct.Struct("<II")


def scene_digest(sim: Sim) -> str:
    """SHA-256 of the resolved scene (defaults filled in, soil and overrides applied)."""
    text = json.dumps(sim.scene_config, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def scene_header(sim: Sim, soil: str | None, overrides: dict[str, Any]) -> dict[str, Any]:
    """The header fields that say which scene a state belongs to."""
    return {
        "soildoze": __version__,
        "scene": sim.scene_name,
        "soil": soil,
        "overrides": json.loads(json.dumps(overrides, sort_keys=True)),
        "scene_sha256": scene_digest(sim),
        "action_len": sim.action_len,
    }


def encode(header: dict[str, Any], actions: NDArray[np.float64]) -> bytes:
    """A state's bytes from its header and its (n, ``header["action_len"]``) actions."""
    acts = np.ascontiguousarray(actions, dtype="<f8").reshape(-1, int(header.get("action_len", 2)))
    text = json.dumps({**header, "version": STATE_VERSION, "n_actions": len(acts)}).encode()
    return MAGIC + _PREFIX.pack(STATE_VERSION, len(text)) + text + acts.tobytes()


def decode(data: bytes, expected: dict[str, Any]) -> tuple[dict[str, Any], NDArray[np.float64]]:
    """The header and (n, k) actions of a state, checked against the env's scene header.

    Args:
        data: bytes from ``get_state``.
        expected: :func:`scene_header` of the env restoring it.

    Returns:
        The header (with ``episode_seed``, ``rng`` and what the writer added) and the
        actions since the episode's reset.

    Raises:
        soildoze.InvalidArgument: (a ``ValueError``) the bytes are not a state, of another
            layout version or soildoze version, or of another scene, soil or overrides;
            the message names what differs.
    """
    if not isinstance(data, bytes | bytearray | memoryview):
        raise InvalidArgument(f"state: expected bytes from get_state(), got {type(data).__name__}")
    data = bytes(data)
    if not data.startswith(MAGIC) or len(data) < len(MAGIC) + _PREFIX.size:
        raise InvalidArgument("state: expected bytes from get_state(), got no SoilDoze state")
    version, size = _PREFIX.unpack_from(data, len(MAGIC))
    if version != STATE_VERSION:
        raise InvalidArgument(
            f"state: expected layout version {STATE_VERSION}, got version {version}"
        )
    start = len(MAGIC) + _PREFIX.size
    try:
        header = json.loads(data[start : start + size])
    except ValueError as e:
        raise InvalidArgument(f"state: expected a JSON header, got invalid JSON ({e})") from None
    if not isinstance(header, dict):
        raise InvalidArgument(f"state: expected a JSON object header, got {type(header).__name__}")
    for key, what in (
        ("soildoze", "saved by soildoze {want} (a replay needs the same core), got {got}"),
        ("scene", "of scene {want!r} (this env's), got one of {got!r}"),
        ("soil", "made with soil={want!r} (this env's), got soil={got!r}"),
        ("overrides", "made with overrides {want} (this env's), got {got}"),
        (
            "scene_sha256",
            "of this env's resolved scene (digest {want:.12}), got digest {got:.12}: the "
            "scene file changed since the state was saved",
        ),
    ):
        if header.get(key) != expected[key]:
            got = header.get(key)
            raise InvalidArgument(
                "state: expected a state " + what.format(got=got, want=expected[key])
            )
    missing = [k for k in ("n_actions", "episode_seed", "rng") if k not in header]
    if missing:
        raise InvalidArgument(f"state: expected a header with {', '.join(missing)}, got none")
    n = int(header["n_actions"])
    body = data[start + size :]
    k = int(expected.get("action_len", 2))
    if len(body) != 8 * k * n:
        raise InvalidArgument(
            f"state: expected {8 * k * n} bytes of actions ({n} steps), got {len(body)}"
        )
    actions = np.frombuffer(body, dtype="<f8").reshape(n, k).astype(np.float64)
    return header, actions


def rng_state(rng: np.random.Generator | None) -> dict[str, Any] | None:
    """A generator's bit-generator state (JSON-safe), or None."""
    return None if rng is None else dict(rng.bit_generator.state)


def rng_from(state: dict[str, Any] | None) -> np.random.Generator | None:
    """A generator in ``state`` (from :func:`rng_state`), or None."""
    if state is None:
        return None
    bit_generator = getattr(np.random, state["bit_generator"])()
    bit_generator.state = state
    return np.random.Generator(bit_generator)
