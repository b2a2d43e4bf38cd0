"""One-line failure messages of the command line and of sweep tables: what went wrong and what
to change, never a traceback."""

from __future__ import annotations

import re

__all__ = ["describe_error"]


# exception class name -> (what it is, what to do); the message itself names the field
_FIXES = {
    "ScenarioError": ("error in scenario", ""),
    "ConfigError": ("error in config", ""),
    "SanityError": ("input check", ""),
    "ModelValueError": ("model parameter", ""),
    "SolveError": ("the simulation failed", ""),
    "OutputError": ("output", ""),
    "UsageError": ("usage", ""),
    "ChannelError": ("log channel", "check the channel map (--map NAME=COLUMN:UNIT)"),
    "FileNotFoundError": ("file not found", "check the path (paths in a TOML file are relative "
                          "to that file)"),
    "IsADirectoryError": ("a folder where a file is needed", "give the file's path"),
    "NotADirectoryError": ("a file where a folder is needed", "check the path"),
    "PermissionError": ("permission denied", "check the path's permissions or choose another"),
    "OSError": ("input/output error", "check the paths and the free disk space"),
    "MemoryError": ("out of memory", "use fewer elements (element_length), a shorter run, a "
                    "longer save_every or fewer channels; `jaxdrill.sanity.estimate` sizes a run"),
    "KeyboardInterrupt": ("interrupted", "rerun the command; a sweep resumes where it stopped"),
    "EquinoxRuntimeError": ("the computation stopped", ""),
    "XlaRuntimeError": ("the computation stopped", ""),
    "JaxRuntimeError": ("the computation stopped", ""),
    "ImportError": ("a module is missing", "install the project with pip install -e '.[test]'"),
    "ModuleNotFoundError": ("a module is missing", "install the project with pip install -e "
                            "'.[test]'"),
}


def describe_error(e: BaseException) -> str:
    """One line: what went wrong and what to change (the text after ``jaxdrill:``)."""
    kind, fix = "error", ""
    for cls in type(e).__mro__:
        if cls.__name__ in _FIXES:
            kind, fix = _FIXES[cls.__name__]
            break
    else:
        if isinstance(e, ValueError):
            kind = "error"
        else:
            kind = f"unexpected error ({type(e).__name__})"
            fix = ("rerun with JAXDRILL_TRACEBACK=1 to see where it happened, and please "
                   "report it")
    text = str(e.args[0]) if isinstance(e, KeyError) and e.args else str(e)
    if isinstance(e, OSError) and e.filename is not None:
        text = f"{e.filename}: {e.strerror or text}"
    text = _first_meaningful(text)
    line = f"{kind}: {text}" if text else kind
    if fix:
        line += f" ({fix})"
    return line


def _first_meaningful(text: str) -> str:
    """Runtime errors from compiled code carry a traceback in their text: keep the message that
    says what failed (equinox's, else the first lines that are not traceback), on one line."""
    lines = [ln.strip() for ln in str(text).splitlines() if ln.strip()]
    for ln in lines:
        m = re.search(r"EquinoxRuntimeError: (.+)", ln)
        if m:
            return _clip(m.group(1))
    lines = [ln for ln in lines if not ln.startswith(("File \"", "Traceback", "^", "---",
                                                      "During handling", "The above"))]
    return _clip(" ".join(lines[:3]))


def _clip(one: str) -> str:
    return one if len(one) <= 600 else one[:597] + "..."