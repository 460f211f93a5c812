"""What every ``sgbot`` command shares: the parser class, the flags declared once, the error wrapper.

* :class:`Parser`: an ``argparse`` parser whose errors are one line, ``sgbot <command>: error: ...``
  (exit 2), without the usage block.
* Flags, the same name and meaning everywhere: :func:`add_seed` (``--seed``), :func:`add_out`
  (``--out``), :func:`add_workers` (``--workers``: processes), :func:`add_threads` (``--threads``:
  threads of one process), :func:`add_progress` (``--no-progress``, ``--quiet``), :func:`add_quiet`,
  and the inputs several commands read: ``--data``, ``--weights``, ``--split``, ``--executor``,
  ``--max-moves``, ``--lift``, ``--ray``, ``--size default|tiny``.
* :func:`default_of`: a default read from the settings dataclass (or the function) that owns it,
  so that no default is written twice; help strings show the same value.
* :func:`run`: calls a command's handler; bad input (``ValueError`` and its subclasses such as
  ``CheckpointError``, ``MethodUnavailable``, ``WorldMismatch``, ``GraphError``; ``OSError`` such as
  ``FileNotFoundError``; the command's own ``ERRORS``) becomes one line on stderr and exit code 2.

This module imports nothing heavy: ``sgbot --help`` loads it and the frame only.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import sys
from collections.abc import Callable, Iterable
from typing import Any, NoReturn

from sgbot.base import vocab

__all__ = [
    "Parser",
    "USER_ERRORS",
    "default_of",
    "add_seed",
    "add_out",
    "add_workers",
    "add_threads",
    "add_progress",
    "add_quiet",
    "progress",
    "add_data",
    "add_weights",
    "add_split",
    "split_of",
    "add_executor",
    "add_max_moves",
    "add_lift",
    "add_ray",
    "ray_of",
    "add_size",
    "finish",
    "run",
    "error_line",
]

#: Exceptions that mean bad arguments or bad input: one line and exit 2, never a traceback.
USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError)

#: ``--split`` choices; ``all`` is every scene.
SPLITS = ("test", "train", "all")


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr, ``PROG: error: MESSAGE``, and exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, error_line(self.prog, message) + "\n")


def default_of(owner: Any, name: str) -> Any:
    """The default of field ``name`` of the dataclass ``owner``, or of parameter ``name`` of the
    callable ``owner`` (a function, or a class's ``__init__``).

    Raises:
        LookupError: ``owner`` has no such field or parameter, or it has no default.
    """
    if dataclasses.is_dataclass(owner):
        for f in dataclasses.fields(owner):
            if f.name == name:
                if f.default is not dataclasses.MISSING:
                    return f.default
                if f.default_factory is not dataclasses.MISSING:
                    return f.default_factory()
                raise LookupError(f"{owner.__name__}.{name} has no default")
        raise LookupError(f"{owner.__name__} has no field {name!r}")
    param = inspect.signature(owner).parameters.get(name)
    if param is None or param.default is inspect.Parameter.empty:
        raise LookupError(f"{getattr(owner, '__qualname__', owner)} has no parameter {name!r} with a default")
    return param.default


# ----------------------------------------------------------------------------- shared flags


def add_seed(p: argparse.ArgumentParser, default: int | None, help: str) -> None:
    """``--seed N``; ``help`` ends without the default (it is added from ``default``)."""
    p.add_argument("--seed", type=int, default=default, help=_with_default(help, default))


def add_out(
    p: argparse.ArgumentParser,
    help: str,
    *,
    default: str | None = None,
    required: bool = False,
    metavar: str = "OUT",
    flags: Iterable[str] = (),
) -> None:
    """``--out PATH`` (``flags``: more spellings of it, e.g. ``-o``)."""
    flags = tuple(flags)
    p.add_argument(
        *(f for f in flags if not f.startswith("--")),
        "--out",
        *(f for f in flags if f.startswith("--")),
        dest="out",
        default=default,
        required=required,
        metavar=metavar,
        help=_with_default(help, default),
    )


def add_workers(
    p: argparse.ArgumentParser, default: int, help: str = "local worker processes", choices: Any = None
) -> None:
    """``--workers N``: processes."""
    p.add_argument(
        "--workers",
        type=int,
        default=default,
        choices=choices,
        metavar="N",
        help=_with_default(help, default),
    )


def add_threads(p: argparse.ArgumentParser, default: int | None, help: str = "threads") -> None:
    """``--threads N``: threads of one process."""
    p.add_argument("--threads", type=int, default=default, metavar="N", help=_with_default(help, default))


def add_progress(p: argparse.ArgumentParser) -> None:
    """``--no-progress`` (no progress bar) and ``--quiet`` (no progress bar and no progress
    messages); read them with :func:`progress`."""
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no progress messages")


def add_quiet(p: argparse.ArgumentParser, help: str = "print nothing but errors") -> None:
    """``--quiet`` alone, for a command without a progress bar."""
    p.add_argument("--quiet", action="store_true", help=help)


def progress(args: argparse.Namespace) -> bool:
    """Whether to show a progress bar (neither ``--no-progress`` nor ``--quiet``)."""
    return not (getattr(args, "no_progress", False) or getattr(args, "quiet", False))


def add_data(p: argparse.ArgumentParser, help: str = "dataset folder", *, required: bool = True) -> None:
    """``--data DIR``: a dataset folder (``sgbot dataset generate``)."""
    p.add_argument("--data", required=required, metavar="DIR", help=help)


def add_weights(p: argparse.ArgumentParser, help: str = "imagination weights folder") -> None:
    """``--weights DIR`` (default: the weights shipped in the package)."""
    p.add_argument("--weights", default=None, metavar="DIR", help=f"{help} (default: the shipped ones)")


def add_split(p: argparse.ArgumentParser, default: str | None, help: str = "scenes") -> None:
    """``--split test|train|all`` (``default`` ``None``: all); read it with :func:`split_of`."""
    default = "all" if default is None else default
    p.add_argument("--split", choices=SPLITS, default=default, help=_with_default(help, default))


def split_of(args: argparse.Namespace) -> str | None:
    """The split name, ``None`` for ``all``."""
    return None if args.split == "all" else args.split


def add_executor(p: argparse.ArgumentParser, names: Iterable[str], default: str, help: str) -> None:
    """``--executor NAME`` among the executor registry's ``names``."""
    p.add_argument("--executor", choices=tuple(names), default=default, help=_with_default(help, default))


def add_segmenter(p: argparse.ArgumentParser, help: str = "how objects are found in the frames") -> None:
    """``--segmenter NAME``: ``ground-truth`` (the simulator's masks), ``geometric`` or ``learned``."""
    p.add_argument(
        "--segmenter",
        choices=vocab.SEGMENTERS,
        default=vocab.SEGMENTERS[0],
        help=_with_default(help, vocab.SEGMENTERS[0]),
    )


def add_frame_files(p: argparse.ArgumentParser, *, required: bool) -> None:
    """``--rgb``, ``--depth`` (one pair per view), ``--intrinsics`` (once or per view),
    ``--extrinsics`` (per view, optional) and ``--depth-scale``: a table from saved RGB-D frames
    (:func:`sgbot.observe.files.load_frame`)."""
    p.add_argument(
        "--rgb",
        action="append",
        required=required,
        default=None,
        metavar="FILE",
        help="colour image of a view (repeat per view)",
    )
    p.add_argument(
        "--depth",
        action="append",
        required=required,
        default=None,
        metavar="FILE",
        help="depth of a view: .png, .npy or .exr",
    )
    p.add_argument(
        "--intrinsics",
        action="append",
        required=required,
        default=None,
        metavar="K.json",
        help="camera intrinsics (once, or per view)",
    )
    p.add_argument(
        "--extrinsics",
        action="append",
        default=None,
        metavar="T.json",
        help="camera pose per view (optional)",
    )
    p.add_argument(
        "--depth-scale",
        type=float,
        default=None,
        metavar="M",
        help="metres per depth unit (default 0.001 for integer depth)",
    )


def add_max_moves(p: argparse.ArgumentParser, default: int, help: str = "bound on the moves") -> None:
    """``--max-moves N``."""
    p.add_argument("--max-moves", type=int, default=default, metavar="N", help=_with_default(help, default))


def add_lift(p: argparse.ArgumentParser, default: float | None, shown: float, help: str) -> None:
    """``--lift M``: the oracle executor's drop height (``shown``: the value it means, for the help)."""
    p.add_argument("--lift", type=float, default=default, metavar="M", help=_with_default(help, shown))


def add_ray(p: argparse.ArgumentParser, help: str) -> None:
    """``--ray [ADDRESS]``: one Ray task per scene; read it with :func:`ray_of`."""
    p.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS", help=help)


def ray_of(args: argparse.Namespace) -> tuple[bool, str | None]:
    """``(use_ray, address)``: ``--ray`` alone starts or joins a local Ray (address ``None``)."""
    return args.ray is not None, args.ray or None


def add_size(p: argparse.ArgumentParser, help: str = "model sizes") -> None:
    """``--size default|tiny`` (tiny: smoke tests)."""
    p.add_argument("--size", choices=("default", "tiny"), default="default", help=help)


def _with_default(help: str, default: Any) -> str:
    return help if default is None else f"{help} (default {default})"


# ----------------------------------------------------------------------------- running a command


def finish(parser: argparse.ArgumentParser, errors: Iterable[type[BaseException] | str] = ()) -> None:
    """Give every parser below ``parser`` (itself included) its program name for the error line
    and the exceptions that count as bad input (:data:`USER_ERRORS` and ``errors``: classes, or
    ``"module:Class"`` for a class whose module must not load before the command runs)."""
    caught = USER_ERRORS + tuple(errors)
    stack = [parser]
    while stack:
        p = stack.pop()
        p.set_defaults(_prog=p.prog, _errors=caught)
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                stack.extend(action.choices.values())


def error_line(prog: str, message: Any) -> str:
    """``PROG: error: MESSAGE`` on one line (the lines of a longer message joined by spaces)."""
    text = " ".join(line.strip() for line in str(message).splitlines() if line.strip())
    return f"{prog}: error: {text or type(message).__name__}"


def run(args: argparse.Namespace) -> int:
    """Run the handler the parser chose (``args.func``); its bad-input exceptions become one line
    on stderr and exit code 2."""
    func: Callable[[argparse.Namespace], int | None] = args.func
    try:
        return int(func(args) or 0)
    except Exception as exc:
        if not isinstance(exc, _loaded(args._errors)):
            raise
        print(error_line(args._prog, exc), file=sys.stderr)
        return 2


def _loaded(errors: Iterable[type[BaseException] | str]) -> tuple[type[BaseException], ...]:
    """The classes of ``errors``; a ``"module:Class"`` whose module is not loaded is left out (nothing
    raised can be an instance of it)."""
    out = []
    for e in errors:
        if isinstance(e, str):
            module, name = e.split(":")
            if module in sys.modules:
                out.append(getattr(sys.modules[module], name))
        else:
            out.append(e)
    return tuple(out)
