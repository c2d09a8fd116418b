"""Text that is safe to show: in a terminal, in a CI log, in a GitHub annotation, in XML.

Node ids, street names and file names come from the input and may hold anything: a newline that
starts a fake ``::error`` workflow command on GitHub, an escape sequence that rewrites the terminal,
a bidi override that shows text in another order, bytes of a file name that are not UTF-8. Every
such string is shown repr-style (``\\n``, ``\\x1b``, ``\\u202e``, ``\\xe9``) before it reaches a
terminal or a log; JSON keeps the values exactly as in the file.
"""

from __future__ import annotations


def _escaped(char: str) -> str:
    return repr(char)[1:-1]


def shown(text) -> str:
    """``text`` on one line with every non-printable character escaped repr-style.

    Non-printable means Python's ``str.isprintable`` is false: the C0 and C1 controls (newline,
    carriage return, ESC, NEL), format characters (bidi overrides, zero-width joiners), line and
    paragraph separators, surrogates. Bytes of a non-UTF-8 file name (``surrogateescape``) are shown
    as ``\\xNN``. A line never begins with ``::`` (a GitHub workflow command).
    """
    s = str(text)
    if s.isprintable():
        return _no_command(s)
    try:
        s = s.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    except UnicodeEncodeError:
        pass
    return _no_command("".join(c if c.isprintable() else _escaped(c) for c in s))


def _no_command(s: str) -> str:
    stripped = s.lstrip()
    if stripped.startswith("::"):
        return s[: len(s) - len(stripped)] + "\\x3a" + stripped[1:]
    return s


def shown_lines(lines) -> str:
    """Lines joined by newlines, each `shown` (a newline inside one line is data, not structure)."""
    return "".join(shown(line) + "\n" for line in lines)


def github_data(text) -> str:
    """The message of a GitHub workflow command: `shown`, then ``%``, CR and LF escaped as GitHub's
    toolkit does (``%25``, ``%0D``, ``%0A``)."""
    return shown(text).replace("%", "%25").replace("\r", "%0D").replace("\n", "%0A")


def github_property(text) -> str:
    """A property of a GitHub workflow command (``file=``, ``title=``): as `github_data`, plus ``:``
    and ``,`` (``%3A``, ``%2C``), which would end the property or the command."""
    return github_data(text).replace(":", "%3A").replace(",", "%2C")


def plain_path(path) -> str:
    """A file name as valid Unicode: bytes that are not UTF-8 as ``\\xNN`` (for JSON documents)."""
    s = str(path)
    try:
        return s.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    except UnicodeEncodeError:
        return s.encode("utf-8", "backslashreplace").decode("utf-8")
