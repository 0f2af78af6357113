"""The observation's layout, as the core defines it: the height map, then proprioception.

An observation is a flat float32 vector: first the height map, ``map_shape[0] *
map_shape[1]`` values row-major, then the proprioception, always its last
``len(PROPRIO_NAMES)`` values, in the order of :data:`PROPRIO_NAMES`. Indexing from the
end keeps code right whatever the map's size:

>>> import numpy as np
>>> from soildoze.observation import proprio_index
>>> obs = np.zeros(138, dtype=np.float32)
>>> float(obs[proprio_index("edge_above_target_m")])
0.0
>>> proprio_index("pitch_rad"), proprio_index("pitch_rad", obs_len=138)
(-8, 130)
"""

from __future__ import annotations

# The core defines the layout (soildoze_core::env::task): names of the proprioception, in
# observation order, units in the names.
from soildoze._core import PROPRIO_NAMES

#: How many proprioceptive values end every observation.
PROPRIO_LEN = len(PROPRIO_NAMES)


def proprio_index(name: str, obs_len: int | None = None) -> int:
    """The index of a proprioceptive value in an observation.

    Args:
        name: One of :data:`PROPRIO_NAMES`.
        obs_len: The observation's length; if None the index counts from the end.

    Returns:
        A negative index from the observation's end (valid for any map size and for a
        batch's last axis), or the absolute index when ``obs_len`` is given.

    Raises:
        KeyError: ``name`` is not a proprioceptive value (the message lists them).
        ValueError: ``obs_len`` is shorter than the proprioception.
    """
    try:
        i = PROPRIO_NAMES.index(name)
    except ValueError:
        raise KeyError(
            f"name: expected one of {', '.join(PROPRIO_NAMES)}, got {name!r}"
        ) from None
    back = i - PROPRIO_LEN
    if obs_len is None:
        return back
    if obs_len < PROPRIO_LEN:
        raise ValueError(
            f"obs_len: expected at least {PROPRIO_LEN} (the proprioception), got {obs_len}"
        )
    return obs_len + back

