"""The project's one command-line convention, shared by every subcommand and the train scripts.

A user error (a bad option value, an unknown name, a malformed file) is printed as ONE line,
``<prog>: error: <message>``, naming the bad value and the allowed ones, and the command exits
with code 2 (argparse's own code for usage errors). Anything else is a bug and keeps its
traceback.

Raise :class:`UserError` (or one of the validation errors listed in :data:`USER_ERRORS`, all
``ValueError`` subclasses raised with a message that names field, value and range) from a
command, and run it through :func:`run`.
"""

from __future__ import annotations

import argparse
import re
import sys
import threading
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

EXIT_USER_ERROR = 2


#: Gymnasium warns on ``make`` of any id for which a newer version is registered. The ``-v0``
#: ids are the paper's EDRES model, kept on purpose beside the coupled ``-v1`` ids (see
#: docs/envs.md, version history): the project's own commands do not repeat that warning on
#: every run (library users still get Gymnasium's warning).
V0_WARNING = r".*RoverSlip/\S+-v0 is out of date"


class UserError(ValueError):
    """A mistake in the user's input; its message names the bad value and the allowed ones."""


def user_error_types() -> tuple[type[BaseException], ...]:
    """The exception types reported as one line (imported lazily: no physics import at start)."""
    from .physics.rover import RoverError
    from .physics.soil import SoilError
    from .physics.terrain import TerrainError

    return (UserError, SoilError, TerrainError, RoverError, FileNotFoundError, IsADirectoryError)


#: top-level module of an optional dependency -> the extra of pyproject.toml that installs it
EXTRAS = {
    "matplotlib": "plots",
    "ray": "ray",
    "stable_baselines3": "train",
    "torch": "train",
    "yaml": "train",
    "moviepy": "render",
    "mujoco": "bench",
}


def missing_extra(e: ModuleNotFoundError) -> str | None:
    """The install hint for a missing optional dependency (``None`` for any other module)."""
    top = (e.name or "").split(".")[0]
    extra = EXTRAS.get(top)
    if extra is None:
        return None
    return (
        f"this command needs {top!r}, which is not installed; "
        f"install it with: pip install 'rover-slip-env[{extra}]'"
    )


def _without_v0_warning(show):
    """``warnings.showwarning`` that drops gymnasium's "-v0 is out of date" message."""

    def showwarning(message, category, *args, **kwargs):
        if issubclass(category, DeprecationWarning) and re.match(V0_WARNING, str(message)):
            return
        show(message, category, *args, **kwargs)

    return showwarning


def run(prog: str, fn: Callable[[], int | None], extra: tuple[type[BaseException], ...] = ()) -> int:
    """Call ``fn()``; a user error becomes one line on stderr and exit code 2.

    So does a missing optional dependency (:data:`EXTRAS`): the line names the extra to install.
    """
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=V0_WARNING, category=DeprecationWarning)
            # gymnasium's import puts its own "once" filter for its warnings in front of this
            # one, and the ids import gymnasium lazily (inside fn): drop the message at display
            warnings.showwarning = _without_v0_warning(warnings.showwarning)
            return int(fn() or 0)
    except ModuleNotFoundError as e:
        hint = missing_extra(e)
        if hint is None:
            raise
        print(f"{prog}: error: {hint}", file=sys.stderr)
        return EXIT_USER_ERROR
    except user_error_types() + tuple(extra) as e:
        msg = str(e) if not isinstance(e, OSError) or not e.filename else f"{e.strerror}: {e.filename}"
        print(f"{prog}: error: {msg}", file=sys.stderr)
        return EXIT_USER_ERROR


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults shown after every option's help; descriptions keep their line breaks.

    An option whose default is ``None`` says in its help what not giving it means (the
    formatter does not append a bare "(default: None)"); flags (``store_true``) are off by
    default and get no suffix either.
    """

    def _get_help_string(self, action):
        if action.default is None or isinstance(action, (argparse._StoreTrueAction, argparse._VersionAction)):
            return action.help
        return super()._get_help_string(action)


def subcommand_parser(prog: str, description: str) -> argparse.ArgumentParser:
    """The parser every subcommand starts from (same formatter everywhere)."""
    return argparse.ArgumentParser(prog=prog, description=description, formatter_class=HelpFormatter)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder (never a half file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path


@contextmanager
def busy(desc: str, disable: bool = False, interval: float = 0.5) -> Iterator[None]:
    """A live elapsed-time line (tqdm, no total) for work that reports no progress of its own.

    Closes cleanly when the block ends, normally or by an exception."""
    from tqdm.auto import tqdm

    bar = tqdm(total=None, desc=desc, bar_format="{desc}: {elapsed}", disable=disable)
    stop = threading.Event()

    def tick():
        while not stop.wait(interval):
            bar.refresh()

    t = threading.Thread(target=tick, daemon=True)
    t.start()
    try:
        yield
    finally:
        stop.set()
        t.join()
        bar.close()
