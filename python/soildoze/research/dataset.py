"""Soil-property estimation datasets: episodes of what a machine senses beside the truth.

``python -m soildoze.research.dataset --scene blade_fee --episodes 100 --out data/fee``
collects episodes of a scene. Per episode the soil is drawn (a preset, its relative
density, and each strength parameter perturbed within its physical range, see
:func:`~soildoze.research.soils.draw_soil`), a policy commands the blade, and every
physics step is recorded: what a machine senses (blade pose and velocity, the commands,
the blade force, the height map ahead) and the ground truth the simulator used
(``true_*`` columns, read back from the Rust core, never the intended values).

Layout of ``DIR``: one Parquet file per episode (``episode_00000.parquet``) and
``manifest.json`` (the collection's config and, per finished episode, its file, steps,
SHA-256 and soil draw). Every file is written to a temporary file and moved into place
(``os.replace``), the manifest after its episode: an interrupted run loses no finished
episode, and a rerun with the same config skips them (a different config is refused).
Episode ``i`` depends only on ``(seed, i)``: the same seed gives the same bytes.

Sensed columns (SI, FEE sign convention: ``fx``, ``fz`` are the tool's force on the soil,
whole blade; the force on the blade is the negative): ``t``, ``x``, ``z`` (cutting edge),
``vx``, ``vz``, ``angle`` (face from the horizontal), ``cmd_depth``, ``cmd_speed``,
``cmd_angle``, ``fx``, ``fz``, ``ahead_height`` (height map on the blade's centre line at
``ahead_offsets_m`` of the manifest ahead of the edge), ``ahead_pile`` (the surcharge
pile's height above it there). Truth columns: ``true_friction_angle``, ``true_cohesion``,
``true_unit_weight``, ``true_delta``, ``true_adhesion`` (as the FEE used them, after the
rig's velocity smoothing), ``true_void_ratio``, ``true_relative_density``, ``true_beta``,
``true_depth``, ``true_surcharge`` (N, whole blade), ``true_alpha``, ``true_rho``,
``true_term_gamma``, ``true_term_c``, ``true_term_q``, ``true_term_ca`` (N, whole blade),
``true_singular``, ``true_pile_solid_m3``.

Scenes are sources (:class:`~soildoze.research.episode.EpisodeSource`, :data:`SOURCES`):
the blade rig's is :class:`~soildoze.research.rig_source.BladeRigSource` (the columns
above); ``--scene soildoze_v0`` (the compact track loader's lane; or ``soildoze_blade_v0``,
the blade on a point-mass carrier) is :class:`~soildoze.research.machine_source.MachineSource`,
the grading env under ``--policy random|scripted|PATH`` (an SB3 model), one row per env
step, with the columns its docstring lists (the truth read per blade slice from the core).
The soil draws are :mod:`soildoze.research.soils`; this module writes and reads the files.
"""

from __future__ import annotations

import argparse
import errno
import hashlib
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import soildoze
from soildoze.research.episode import DatasetError, Episode, EpisodeSource
from soildoze.research.machine_source import MachineSource
from soildoze.research.rig_source import RIG_POLICIES, BladeRigSource
from soildoze.research.soils import SOIL_RANGES

#: Version of the on-disk layout; a manifest of another version is refused.
FORMAT_VERSION = 1
MANIFEST = "manifest.json"

#: Sources by scene name.
SOURCES: dict[str, Callable[..., EpisodeSource]] = {
    "blade_fee": lambda **kw: BladeRigSource("blade_fee", **kw),
    "blade_default": lambda **kw: BladeRigSource("blade_default", **kw),
    "soildoze_v0": lambda **kw: MachineSource("soildoze_v0", **kw),
    "soildoze_blade_v0": lambda **kw: MachineSource("soildoze_blade_v0", **kw),
}
#: Policies by scene (a machine scene also takes the path of an SB3 model).
POLICIES: dict[str, tuple[str, ...]] = {
    "blade_fee": tuple(RIG_POLICIES),
    "blade_default": tuple(RIG_POLICIES),
    "soildoze_v0": ("random", "scripted"),
    "soildoze_blade_v0": ("random", "scripted"),
}


# ---------------------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------------------


def _pyarrow() -> Any:
    try:
        import pyarrow
        import pyarrow.parquet  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise DatasetError(
            "pyarrow is not installed; run pip install 'soildoze[research]'"
        ) from exc
    return pyarrow


def episode_table(ep: Episode) -> Any:
    """The episode as a ``pyarrow.Table`` (2-D columns become fixed-size lists)."""
    pa = _pyarrow()
    arrays, names = [], []
    for k, v in ep.columns.items():
        v = np.asarray(v)
        if v.ndim == 2:
            flat = pa.array(np.ascontiguousarray(v, dtype=np.float64).reshape(-1))
            arrays.append(pa.FixedSizeListArray.from_arrays(flat, v.shape[1]))
        else:
            arrays.append(pa.array(v))
        names.append(k)
    return pa.Table.from_arrays(arrays, names=names)


def _episode_name(i: int) -> str:
    return f"episode_{i:05d}.parquet"


def _atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Writes ``path`` through a temporary file beside it, then ``os.replace``.

    On any error the temporary file is removed and a :class:`DatasetError` names the file
    and says what to do.
    """
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            raise DatasetError(
                f"{path.parent}: the disk is full while writing {path.name}; finished episodes "
                "are kept, free some space and rerun the same command to resume"
            ) from exc
        raise DatasetError(
            f"{path.parent}: cannot write {path.name}: {exc.strerror or exc}"
        ) from exc


def _write_parquet(table: Any, path: Path) -> None:
    import pyarrow.parquet as pq

    pq.write_table(table, path, compression="zstd")


def _write_json(obj: Any, path: Path) -> None:
    path.write_text(json.dumps(obj, indent=1, sort_keys=True) + "\n")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _prepare_folder(out: Path) -> None:
    """Creates ``out`` and proves it writable, or raises a DatasetError naming it."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise DatasetError(
            f"{out}: the output folder is not writable ({exc.strerror or exc}); choose another "
            "--out or fix its permissions"
        ) from exc
    # Temporary files of an interrupted run: never finished, safe to drop.
    for stale in out.glob(".*.tmp-*"):
        try:
            stale.unlink()
        except OSError:
            pass


def collect(
    scene: str,
    episodes: int,
    out: str | os.PathLike[str],
    *,
    seed: int = 0,
    policy: str = "random",
    duration_s: float = 6.0,
    overrides: dict[str, float | int | bool | str] | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Collects ``episodes`` episodes of ``scene`` into ``out`` (resuming if started).

    Args:
        scene: A key of :data:`SOURCES` (``blade_fee``, ``blade_default``).
        episodes: How many episodes the dataset holds when done.
        out: The dataset folder (created if missing).
        seed: The dataset's seed: episode ``i`` is drawn from ``(seed, i)``.
        policy: The policy's name (``random``).
        duration_s: Simulated time per episode, s.
        overrides: Scene overrides by key or dotted path.
        progress: Show a progress bar (tqdm).

    Returns:
        The manifest.

    Raises:
        DatasetError: An unwritable folder, a full disk, an unknown scene or policy, or a
            folder holding a dataset of another config.
    """
    if scene not in SOURCES:
        raise DatasetError(f"scene: expected one of {sorted(SOURCES)}, got {scene!r}")
    if episodes < 0:
        raise DatasetError(f"episodes: expected a count >= 0, got {episodes}")
    _pyarrow()
    out = Path(out)
    _prepare_folder(out)
    source = SOURCES[scene](policy=policy, duration_s=duration_s, overrides=overrides)
    config = {
        "format_version": FORMAT_VERSION,
        "scene": scene,
        "seed": int(seed),
        "policy": policy,
        "duration_s": float(duration_s),
        "overrides": dict(sorted((overrides or {}).items())),
        "soil_ranges": {k: list(v) for k, v in SOIL_RANGES.items()},
        "soildoze_version": soildoze.__version__,
        **source.info(),
    }
    manifest_path = out / MANIFEST
    manifest: dict[str, Any] = {"config": config, "episodes": {}}
    if manifest_path.exists():
        try:
            old = json.loads(manifest_path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise DatasetError(f"{manifest_path}: unreadable manifest ({exc})") from exc
        if old.get("config") != config:
            diff = sorted(k for k in set(config) | set(old.get("config", {}))
                          if config.get(k) != old.get("config", {}).get(k))
            raise DatasetError(
                f"{out}: holds a dataset of another config (differs in {', '.join(diff)}); "
                "use another --out or the same arguments to resume"
            )
        manifest = old
    done = manifest["episodes"]
    todo = []
    for i in range(episodes):
        entry = done.get(str(i))
        path = out / _episode_name(i)
        if entry is not None and path.exists() and _sha256(path) == entry["sha256"]:
            continue
        done.pop(str(i), None)
        todo.append(i)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=episodes, initial=episodes - len(todo), desc=f"{scene} episodes",
                   unit="ep", file=sys.stderr)
    try:
        for i in todo:
            rng = np.random.default_rng([int(seed), i])
            ep = source.episode(i, rng)
            table = episode_table(ep)
            path = out / _episode_name(i)
            _atomic_write(path, lambda p, t=table: _write_parquet(t, p))
            done[str(i)] = {"file": path.name, "steps": table.num_rows,
                            "sha256": _sha256(path), **ep.meta}
            manifest["episodes"] = dict(sorted(done.items(), key=lambda kv: int(kv[0])))
            _atomic_write(manifest_path, lambda p: _write_json(manifest, p))
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    if not todo and not manifest_path.exists():
        _atomic_write(manifest_path, lambda p: _write_json(manifest, p))
    return manifest


def load(data: str | os.PathLike[str]) -> tuple[dict[str, Any], list[Any]]:
    """Reads a dataset: its manifest and one ``pyarrow.Table`` per finished episode.

    Args:
        data: The dataset folder.

    Returns:
        ``(manifest, tables)``, the tables in episode order.
    """
    import pyarrow.parquet as pq

    folder = Path(data)
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{folder}: no readable {MANIFEST} ({exc})") from exc
    entries = sorted(manifest["episodes"].items(), key=lambda kv: int(kv[0]))
    return manifest, [pq.read_table(folder / e["file"]) for _, e in entries]


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m soildoze.research.dataset --scene S --episodes N --out DIR``."""
    ap = argparse.ArgumentParser(prog="python -m soildoze.research.dataset",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("--scene", required=True, choices=sorted(SOURCES))
    ap.add_argument("--episodes", required=True, type=int)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--policy", default="random",
                    help="random (default) or, for a grading scene, scripted or an SB3 model path")
    ap.add_argument("--duration", type=float, default=6.0, help="simulated s per episode")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    try:
        m = collect(args.scene, args.episodes, args.out, seed=args.seed, policy=args.policy,
                    duration_s=args.duration, progress=not args.no_progress)
    except DatasetError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{len(m['episodes'])} episodes in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
