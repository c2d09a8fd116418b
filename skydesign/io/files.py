"""Writing outputs: atomic replacement, write-through for pipes and devices, and the checks made
before anything is written (no output overwrites an input or another output)."""

from __future__ import annotations

import json
import math
import os
import stat
import tempfile
from dataclasses import dataclass
from pathlib import Path

from skydesign.errors import InputError


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write text through a temporary file in the same folder and a rename: never half a file.

    A file name that is not UTF-8 reaches Python as lone surrogates; they are written back as the
    bytes they stood for, never raised as an error after other outputs were written.
    """
    try:
        data = text.encode("utf-8")
    except UnicodeEncodeError:
        data = text.encode("utf-8", "surrogateescape" if _only_escaped_bytes(text) else "backslashreplace")
    write_bytes_atomic(path, data)


def _only_escaped_bytes(text: str) -> bool:
    try:
        text.encode("utf-8", "surrogateescape")
    except UnicodeEncodeError:
        return False
    return True


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` safely (see `output_target`).

    A regular file (or a symlink to one, or a new file) is replaced atomically: a temporary file in
    the target's own folder, renamed over it, with the target's permissions. A FIFO or a character
    device (``/dev/null``, a terminal, ``/dev/stdout``) is written through, never replaced.
    """
    target = output_target(path)
    if target.stream:
        _write_through(path, target, data)
    else:
        _replace_atomically(path, target.path, data)


def _write_through(path, target: "OutputTarget", data: bytes) -> None:
    flags = os.O_WRONLY | (os.O_APPEND if target.regular else 0)
    try:
        fd = os.open(path, flags)
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror or exc}")


def _replace_atomically(path, real: Path, data: bytes) -> None:
    folder = real.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{real.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror or exc}; choose a writable folder")
    try:
        try:
            mode = stat.S_IMODE(os.stat(real).st_mode)
        except OSError:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask  # mkstemp makes 0600; new outputs get the usual permissions
        os.chmod(tmp, mode)
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, real)
    except BaseException as exc:  # also KeyboardInterrupt and the CLI's SIGTERM: no .tmp is left
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise InputError(f"cannot write {path}: {exc.strerror or exc}; choose a writable folder")
        raise


@dataclass(frozen=True)
class OutputTarget:
    """Where an output path really leads.

    Attributes
    ----------
    path : the file written: symlinks resolved.
    stream : a FIFO, a character device or a descriptor of this process (``/dev/stdout``): written
        through, never replaced by a rename.
    regular : the target is an existing regular file.
    exists : the target exists.
    """

    path: Path
    stream: bool
    regular: bool
    exists: bool


def _through_proc(path: str) -> bool:
    """Whether ``path`` leads through ``/proc`` (``/dev/stdout``, ``/dev/fd/N``): a descriptor of ours."""
    hop = os.path.abspath(path)
    for _ in range(40):
        if os.path.realpath(os.path.dirname(hop)).startswith("/proc/"):
            return True
        try:
            link = os.readlink(hop)
        except OSError:
            return False
        hop = os.path.join(os.path.dirname(hop), link)
    return False


def output_target(path: str | Path) -> OutputTarget:
    """Classify an output path; `InputError` for one that can never be written (folder, socket, ...)."""
    path = str(path)
    try:
        st = os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        return OutputTarget(Path(os.path.realpath(path)), stream=False, regular=False, exists=False)
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror or exc}; choose another output file")
    mode = st.st_mode
    if stat.S_ISDIR(mode):
        raise InputError(f"cannot write {path}: it is a folder; give a file name")
    if stat.S_ISCHR(mode) or stat.S_ISFIFO(mode):
        return OutputTarget(Path(path), stream=True, regular=False, exists=True)
    if not stat.S_ISREG(mode):
        what = "a block device" if stat.S_ISBLK(mode) else "a socket" if stat.S_ISSOCK(mode) else "not a regular file"
        raise InputError(f"cannot write {path}: it is {what}; skydesign writes regular files, FIFOs and character devices")
    if _through_proc(path):
        return OutputTarget(Path(path), stream=True, regular=True, exists=True)
    return OutputTarget(Path(os.path.realpath(path)), stream=False, regular=True, exists=True)


def _same_file(a: str | Path, b: str | Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def _writable_problem(name: str, path: str, target: OutputTarget) -> str | None:
    """Why an output cannot be written, or None; nothing is created."""
    if target.stream:
        return None if os.access(path, os.W_OK) else f"{name}: cannot write {path}: permission denied; choose another output file"
    if target.exists and not os.access(target.path, os.W_OK):
        return f"{name}: cannot write {path}: the file is read-only; make it writable or choose another output file"
    folder = target.path.parent
    while not os.path.lexists(folder) and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        return f"{name}: cannot write {path}: {folder} is a file, not a folder; choose a writable folder"
    if not os.access(folder, os.W_OK | os.X_OK):
        return f"{name}: cannot write {path}: the folder {folder} is not writable; choose a writable folder"
    return None


def check_outputs(outputs, inputs) -> None:
    """Before anything is written: every output can be written and none is an input or another output.

    ``outputs`` are ``(name, path)`` pairs (``name`` as the user gave it, e.g. ``--json``; a path of
    None or ``-`` is skipped); ``inputs`` the paths read (network, config, spec; None skipped).
    Symlinks and hard links are seen through. Raises `InputError` with every problem.
    """
    problems: list[str] = []
    inputs = [str(p) for p in inputs if p is not None]
    seen: list[tuple[str, str, OutputTarget]] = []
    for name, path in outputs:
        if path is None or str(path) == "-":
            continue
        path = str(path)
        try:
            target = output_target(path)
        except InputError as exc:
            problems += [f"{name}: {p}" for p in exc.problems]
            continue
        clash = next((src for src in inputs if _same_file(path, src)), None)
        if clash is not None:
            problems.append(f"{name} {path} is the input file {clash}; skydesign never overwrites its input: "
                            "choose another output file")
            continue
        other = next((n for n, p, t in seen if not (t.stream and target.stream) and _same_file(path, p)), None)
        if other is not None:
            problems.append(f"{name} {path} is also the {other} file; give each output its own file")
            continue
        problem = _writable_problem(name, path, target)
        if problem:
            problems.append(problem)
        seen.append((name, path, target))
    if problems:
        raise InputError(problems)


def refuse_overwriting_input(output: str | Path, input_path: str | Path) -> None:
    """An input file is never overwritten (docs/interface.md); symlinks and hard links are seen through."""
    if str(output) != "-" and input_path is not None and _same_file(output, input_path):
        raise InputError(f"output {output} is the input file; skydesign never overwrites its input: choose -o/--output")


def json_text(data) -> str:
    return json.dumps(data, indent=2, allow_nan=False) + "\n"


def json_number(x, digits: int = 6) -> float | None:
    """``x`` rounded to ``digits`` decimals for a JSON document; None for None, inf and NaN."""
    if x is None:
        return None
    x = float(x)
    return round(x, digits) if math.isfinite(x) else None


def write_geojson(path: str | Path, text: str, input_path: str | Path | None = None) -> None:
    """Write GeoJSON text (from `skydesign.export.geojson`) atomically; never over the input file."""
    if input_path is not None:
        refuse_overwriting_input(path, input_path)
    write_text_atomic(path, text)


def network_stem(name: str) -> str:
    """A network file's name without its GraphML suffix (``.graphml``, ``.xml``, ``.gml``), the stem
    every default output is named after."""
    for suffix in (".graphml", ".xml", ".gml"):
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return name
