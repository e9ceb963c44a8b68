"""What ``tfbench train`` does with the run directory it finds: start, resume, keep or refuse.

:func:`prepare_run_dir` decides before anything is written (see docs/reliability.md):

- no ``settings.json``: a new run (``--resume`` or not);
- a run there and no ``--resume``: refused (``--resume`` or another ``--name``);
- a run of another algorithm, aid, environment or seed: refused, naming both;
- a finished run (``done.json``): kept as it is; a total above its own is refused (finished runs
  are not extended: a resumed model, its normalization statistics, replay buffer, learning-rate
  schedule and aids would not all continue where they stopped);
- a checkpoint (``checkpoint/state.json``): resumed from it;
- no checkpoint: if the earlier attempt wrote one (its ``progress.json`` reached the
  checkpoint step, or a partial ``checkpoint/`` is left), it is gone and restarting would
  silently drop that work: refused unless ``--restart``. Otherwise (killed before its first
  checkpoint) the run restarts from step 0. Either way the earlier attempt's files (settings,
  monitor and TensorBoard logs, progress, imitation log) move to ``attempt-<k>/`` first: no
  log of an earlier attempt is overwritten.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from baselines.common.errors import UserError
from baselines.common.lock import LOCK_NAME

__all__ = ["IDENTITY", "prepare_run_dir", "keep_earlier_attempt"]

#: The settings that make a run what it is: a resume must give the same.
IDENTITY = ("algo", "aid", "env_id", "seed")
_FLAGS = {"algo": "--algo", "aid": "--aid", "env_id": "--env", "seed": "--seed"}


def _saved(run_dir: Path) -> dict:
    try:
        return dict(json.loads((run_dir / "settings.json").read_text())["settings"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise UserError(f"cannot read {run_dir / 'settings.json'}: {type(exc).__name__}: {exc}") from None


def _check_same_run(settings, saved: dict) -> None:
    """Refuse to resume a run of another algorithm, aid, environment or seed."""
    for key in IDENTITY:
        if key in saved and saved[key] != getattr(settings, key):
            name = key.replace("_", " ")
            what = f"a {saved[key]} run" if key == "algo" else f"a run of {name} {saved[key]}"
            raise UserError(f"{settings.run_dir} holds {what} (settings.json); {_FLAGS[key]} "
                            f"{getattr(settings, key)} cannot resume it: give {_FLAGS[key]} "
                            f"{saved[key]}, or another --name for a new run")


def _check_not_extended(run_dir: Path, saved: dict, total: int) -> None:
    """Refuse a total above a finished run's (the steps it was asked for, or trained)."""
    try:
        done = int(json.loads((run_dir / "done.json").read_text())["steps"])
    except (OSError, ValueError, KeyError, TypeError):
        done = 0
    own = max(done, int(saved.get("timesteps") or 0))
    if total > own:
        raise UserError(f"{run_dir} is a finished run of {done} steps; finished runs are not "
                        f"extended (--timesteps {total}): train a new run with another --name, "
                        f"or leave this one as it is")


def _checkpoint_was_written(run_dir: Path, saved: dict) -> bool:
    """Whether the earlier attempt wrote a checkpoint (that is gone now)."""
    if (run_dir / "checkpoint").exists():  # left by a deletion or a write cut short
        return True
    every = int(saved.get("checkpoint_freq") or 0)
    try:
        steps = int(json.loads((run_dir / "progress.json").read_text())["steps"])
    except (OSError, ValueError, KeyError, TypeError):
        return False
    return every > 0 and steps >= every


def keep_earlier_attempt(run_dir: Path) -> Path:
    """Move every file of ``run_dir`` (but the lock and earlier attempts) to ``attempt-<k>/``."""
    k = 1
    while (run_dir / f"attempt-{k}").exists():
        k += 1
    kept = run_dir / f"attempt-{k}"
    kept.mkdir()
    for path in sorted(run_dir.iterdir()):
        if path.name != LOCK_NAME and not (path.name.startswith("attempt-") and path.is_dir()):
            os.replace(path, kept / path.name)
    return kept


def prepare_run_dir(settings, total: int) -> str:
    """What to do with ``settings.run_dir``: ``"new"``, ``"resume"``, ``"finished"`` or ``"restart"``.

    On ``"restart"`` the earlier attempt's files have been moved to ``attempt-<k>/`` (and that
    said on stdout). See the module docstring for the rules.

    Raises
    ------
    UserError
        A run there without ``--resume``; a run of other settings; a finished run asked for more
        steps; a run whose checkpoint is gone, without ``--restart``.
    """
    run_dir = Path(settings.run_dir)
    if not (run_dir / "settings.json").exists():
        return "new"
    if not settings.resume:
        raise UserError(f"{run_dir} already holds a run; use --resume or another --name")
    saved = _saved(run_dir)
    _check_same_run(settings, saved)
    if (run_dir / "done.json").exists():
        _check_not_extended(run_dir, saved, total)
        return "finished"
    from baselines.training.callbacks import recover_checkpoint

    if recover_checkpoint(run_dir / "checkpoint"):
        print(f"{run_dir}: put back the checkpoint that an interrupted checkpoint write left "
              "beside checkpoint/")
    if (run_dir / "checkpoint" / "state.json").exists():
        return "resume"
    if _checkpoint_was_written(run_dir, saved) and not settings.restart:
        raise UserError(f"the checkpoint of {run_dir} is gone (no checkpoint/state.json, though the "
                        "earlier attempt wrote one): --resume would start again from step 0; pass "
                        "--restart to do so (the earlier attempt's files are kept in attempt-<k>/)")
    kept = keep_earlier_attempt(run_dir)
    print(f"{run_dir}: no checkpoint to resume from; training again from step 0 (the earlier "
          f"attempt's files are in {kept})")
    return "restart"
