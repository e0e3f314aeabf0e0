"""The one outcome check of the fuzz tests: a program gives segments or a GCodeError, never
another exception."""

from __future__ import annotations

from gcode import GCodeError, Source, interpret


def outcome(text: str, name: str, dialect: str, settings) -> str:
    """``"ok"`` (segments to the end) or ``"error"`` (a ``GCodeError``) for ``text`` run under
    ``errors="collect"``; any other exception fails with the program shown."""
    try:
        for _ in interpret(Source.from_text(text, name=name), dialect=dialect, settings=settings,
                           errors="collect"):
            pass
        return "ok"
    except GCodeError:
        return "error"
    except Exception as exc:  # noqa: BLE001 - the point of the fuzz tests
        raise AssertionError(f"{name} ({dialect}) raised {type(exc).__name__}: {exc}\n"
                             f"--- program ---\n{text}") from exc
