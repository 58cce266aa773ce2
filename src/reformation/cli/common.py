"""What every command shares: option types, the one law syntax, ``--set``, the run summary.

Every refusal is an :class:`~reformation.config.validation.InputError` whose message names
the option, the constraint and the value received; :func:`reformation.cli.main.main`
prints it as one line and exits with status 2.
"""

from __future__ import annotations

import argparse
import math

from reformation.config.validation import InputError, suggest

__all__ = ["integer", "real", "law_spec", "law_list", "law_help", "assignments", "plural", "summary",
           "output_folder"]


# --- option types (argparse) ------------------------------------------------------------------
# An ArgumentTypeError's message "must be ..." becomes "--option must be ...; got VALUE"
# (reformation.cli.main.Parser.error).

def integer(low: int | None = None):
    """An argparse type: an integer, ``>= low`` if given."""
    need = "an integer" if low is None else f"an integer >= {low}"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {need}; got {text!r}") from None
        if low is not None and value < low:
            raise argparse.ArgumentTypeError(f"must be {need}; got {value}")
        return value

    parse.__name__ = "integer"
    return parse


def real(low: float = 0.0, *, strict: bool, unit: str = ""):
    """An argparse type: a finite number ``> low`` (``strict``) or ``>= low``, in ``unit``."""
    need = f"a finite number {'>' if strict else '>='} {low:g}{' ' + unit if unit else ''}"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {need}; got {text!r}") from None
        if not math.isfinite(value) or value < low or (strict and value == low):
            raise argparse.ArgumentTypeError(f"must be {need}; got {value!r}")
        return value + 0.0                      # -0.0 is 0.0 (numpy's normal refuses a scale of -0.0)

    parse.__name__ = "number"
    return parse


# --- laws: one syntax for every command ---------------------------------------------------------

def law_help(what: str) -> str:
    """Help text of a law option: the syntax and the registered laws."""
    from reformation.avoidance import law_names

    return (f"{what}: NAME or NAME:key=value,... (e.g. orca:time_horizon=3); registered: "
            f"{', '.join(law_names())} (and any a --plugin module registers)")


def _name_hint(name: str, names: list[str]) -> str:
    by_case = [n for n in names if n.lower() == name.lower()]
    return f"; did you mean '{by_case[0]}'?" if by_case else suggest(name, names)


def law_spec(text: str, option: str = "--law") -> tuple[str, dict]:
    """``NAME`` or ``NAME:key=value,...`` as ``(name, params)``, the name registered.

    The parser is :func:`reformation.studies.audit.parse_law_spec`, the one ``compare`` and
    ``audit`` use; an unknown name gets the nearest registered one, whatever its case
    (``APF`` -> ``apf``).
    """
    from reformation.avoidance import law_names
    from reformation.studies.audit import parse_law_spec

    try:
        name, params = parse_law_spec(text)
    except InputError as exc:
        msg = str(exc)
        raise InputError(f"{option}{msg[3:]}" if msg.startswith("law ") else f"{option}: {msg}") from None
    names = law_names()
    if name not in names:
        raise InputError(f"{option} must name a registered law ({', '.join(names)}); got {name!r}"
                         f"{_name_hint(name, names)}")
    return name, params


def law_list(text: str, option: str = "--laws") -> list[str]:
    """A comma-separated list of laws, each ``NAME`` or ``NAME:key=value,...``.

    A ``key=value`` item belongs to the law before it, so
    ``paper,paper:cross_sign=textbook,gain=0.4`` is two laws. Every law is checked.
    """
    specs: list[str] = []
    for item in (x.strip() for x in text.split(",")):
        if not item:
            continue
        if "=" in item and ":" not in item.split("=", 1)[0]:          # a parameter of the law before it
            if not specs or ":" not in specs[-1]:
                raise InputError(f"{option} items must be NAME or NAME:key=value; got {item!r}")
            specs[-1] += f",{item}"
        else:
            specs.append(item)
    if not specs:
        raise InputError(f"{option} must name at least one law; got {text!r}")
    for spec in specs:
        law_spec(spec, option)
    return specs


# --- --set ----------------------------------------------------------------------------------

def assignments(items: list[str] | None) -> dict:
    """``--set KEY=VALUE`` items as overrides (:func:`reformation.config.scenario.parse_assignments`)."""
    from reformation.config.scenario import parse_assignments

    items = list(items or [])
    try:
        return parse_assignments(items)
    except InputError:
        raise
    except ValueError as exc:                  # e.g. an integer of 5,000 digits (Python's limit)
        bad = next((i for i in items if _value_fails(i)), items[-1] if items else "")
        key, _, value = bad.partition("=")
        raise InputError(f"--set {key} must be a TOML value or a bare word; got {value!r} ({exc})") from None


def _value_fails(item: str) -> bool:
    from reformation.config.scenario import parse_assignments

    try:
        parse_assignments([item])
    except ValueError:
        return True
    return False


# --- words -------------------------------------------------------------------------------------

def plural(n: int, word: str, many: str | None = None) -> str:
    """``1 law``, ``2 laws``, ``0 laws``."""
    return f"{n} {word if n == 1 else (many or word + 's')}"


# --- the run summary -------------------------------------------------------------------------

def _fmt(x, fmt="{:.3f}"):
    if x is None:
        return "-"
    return fmt.format(x) if isinstance(x, float) else str(x)


def tolerated_text(m: dict, tolerated: str | None = None) -> str:
    """What Theorem 2 tolerates, or why it was not computed."""
    if tolerated is not None:
        return tolerated
    value = m.get("predicted_resilience")
    if value is not None:
        return str(value)
    from reformation.core.sizes import DENSE_CHECK_MAX_AGENTS

    return f"not computed above {DENSE_CHECK_MAX_AGENTS:,} agents"


def summary(name: str, m: dict, *, tolerated: str | None = None) -> str:
    """The block ``reformation run`` prints for one run (``m``: its metrics.json)."""
    rows = [
        ("law", m["law"]),
        ("min clearance [m]", _fmt(m.get("min_clearance"))),
        ("collisions (obstacle / agent)", f"{_fmt(m.get('collisions'))} / {_fmt(m.get('agent_collisions'))}"),
        ("min agent separation [m]", _fmt(m.get("min_agent_separation"))),
        ("links broken / recovered", f"{m['links_broken']} / {m['links_recovered']}"),
        ("max arcs down at once", f"{m['max_simultaneous_outage']} (tolerated: {tolerated_text(m, tolerated)})"),
        ("links down at end", _fmt(m["links_down_at_end"])),
        ("extra links", _fmt(m["extra_links"])),
        ("final formation error [m]", _fmt(m["final_formation_error"], "{:.3g}")),
        ("formation restored", "yes" if m["formation_restored"] else "no"),
        ("recovery time [s]", _fmt(m["recovery_time"], "{:.2f}")),
        ("deadlocked agents", _fmt(m.get("deadlocked_agents"))),
        ("steps (dt)", f"{m['steps']} ({m['dt']:g} s)"),
    ]
    if m.get("min_wall_clearance") is not None:         # a run with walls
        rows.insert(3, ("min wall clearance [m] / wall collisions",
                        f"{_fmt(m.get('min_wall_clearance'))} / {_fmt(m.get('wall_collisions'))}"))
    width = max(len(k) for k, _ in rows)
    return "\n".join([f"== {name} =="] + [f"  {k:<{width}}  {v}" for k, v in rows])


# --- output folders ------------------------------------------------------------------------------

def output_folder(path):
    """An :class:`~reformation.outputs.save.OutputFolder` for ``--out`` (checked now)."""
    from reformation.outputs.save import OutputFolder

    return OutputFolder(path, option="--out")
