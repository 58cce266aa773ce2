"""Registries: name -> class, with built-in entries loaded lazily from entry points.

A :class:`Registry` maps a name to a class. A built-in entry is declared as an *entry
point*, a string ``"package.module:Attribute"``, and its module is imported (with
:mod:`importlib`) only when the name is first looked up: the same pattern as Gymnasium's
``gymnasium.envs.registration`` (``register(id, entry_point="module:Class")``). So this
module, and :mod:`reformation.config` with it, imports no algorithm, yet every registered
name is known from the start: :mod:`reformation.config.scenario` checks a law's name and
parameters, and the dynamics model's name, while it loads a file.

A module may also register its classes itself with the :meth:`Registry.register`
decorator (the avoidance laws do). A class that matches the entry point declared for its
name (same module, same qualified name) resolves that entry; any other second
registration of a name is an error. Either way a lookup gives the same class whichever
module was imported first.

Two registries: :data:`LAWS` (avoidance laws, ``avoidance.law``) and :data:`DYNAMICS`
(agent dynamics models, ``agents.dynamics``). The functions :func:`register`,
:func:`law_names`, :func:`law_class`, :func:`make_law` and :func:`switch_law` work on
:data:`LAWS`; :mod:`reformation.avoidance` re-exports them.
"""

from __future__ import annotations

import dataclasses
import importlib
import threading

from reformation.config.validation import InputError, build, suggest

__all__ = ["add_plugin_module", "plugin_modules", "DYNAMICS", "LAWS", "Registry", "law_class", "law_names", "make_law", "register", "switch_law",
           "unregister"]


class Registry:
    """Names -> classes, with lazily loaded entry points.

    Parameters
    ----------
    kind : str
        What the entries are, in error messages (``"avoidance law"``).
    field : str
        The scenario field that names an entry, in error messages (``"avoidance.law"``).
    entry_points : dict, optional
        Built-in entries ``{name: "module:Attribute"}``, loaded on first lookup.
    set_name : bool
        Set ``cls.name = name`` on each class when it is registered or loaded.
    dataclasses_only : bool
        Refuse (``TypeError``) a class that is not a dataclass: entries whose fields are
        their parameters, as laws and dynamics models are.
    """

    def __init__(self, kind: str, field: str, entry_points: dict | None = None, *, set_name: bool = False,
                 dataclasses_only: bool = False):
        self.kind = kind
        self.dataclasses_only = dataclasses_only
        self.field = field
        self.set_name = set_name
        self._entries: dict[str, type | str] = {}
        self._builtin = frozenset(entry_points or {})
        self._lock = threading.RLock()
        for name, target in (entry_points or {}).items():
            self.add(name, target)

    # --- registration -----------------------------------------------------------------

    def add(self, name: str, target):
        """Register ``target`` (a class, or an entry point ``"module:Attribute"``) as ``name``.

        A class whose module and qualified name match the entry point declared for ``name``
        resolves that entry (a built-in registering itself on import); any other repeated
        name raises ``ValueError``.
        """
        if not isinstance(name, str) or not name:
            raise ValueError(f"{self.kind} name must be a non-empty string; got {name!r}")
        if isinstance(target, str) and ":" not in target:
            raise ValueError(f"{self.kind} '{name}': entry point must be 'module:Attribute'; got {target!r}")
        with self._lock:
            old = self._entries.get(name)
            if old is not None and not (isinstance(old, str) and not isinstance(target, str)
                                        and old == _spec_of(target)):
                raise ValueError(f"{self.kind} '{name}' is already registered")
            if self.dataclasses_only and not isinstance(target, str) and not (
                    isinstance(target, type) and dataclasses.is_dataclass(target)):
                raise TypeError(f"{self.kind} '{name}' must be a dataclass (its fields are its parameters); "
                                f"got {target!r}")
            if not isinstance(target, str) and self.set_name:
                target.name = name
            self._entries[name] = target
        return target

    def register(self, name: str):
        """Class decorator: ``@REGISTRY.register("name")``."""
        def deco(cls):
            return self.add(name, cls)
        return deco

    def unregister(self, name: str) -> None:
        """Remove a plug-in registered with :meth:`register`; the built-ins (declared entry
        points) cannot be removed."""
        with self._lock:
            if name in self._builtin:
                raise ValueError(f"{self.kind} '{name}' is built in and cannot be unregistered")
            if name not in self._entries:
                raise KeyError(f"{self.kind} '{name}' is not registered")
            del self._entries[name]

    # --- lookup -----------------------------------------------------------------------

    def names(self) -> list[str]:
        """Every registered name, sorted (nothing is imported)."""
        return sorted(self._entries)

    def __contains__(self, name) -> bool:
        return isinstance(name, str) and name in self._entries

    def entry_point(self, name: str) -> str:
        """``"module:Attribute"`` of ``name`` (loaded or not)."""
        target = self._entries[self.check_name(name)]
        return target if isinstance(target, str) else _spec_of(target)

    def is_loaded(self, name: str) -> bool:
        return not isinstance(self._entries.get(name, ""), str)

    def check_name(self, name, field: str | None = None) -> str:
        """``name`` if registered, else an :class:`InputError` naming ``field`` with the
        registered names and the nearest one. Imports nothing."""
        if name not in self:
            choices = self.names()
            raise InputError(f"{field or self.field} must be one of {', '.join(choices)}; got {name!r}"
                             f"{suggest(str(name), choices)}")
        return name

    def get(self, name) -> type:
        """The class registered as ``name``, importing its module on first use."""
        target = self._entries[self.check_name(name)]
        if not isinstance(target, str):
            return target
        module_name, _, attr = target.partition(":")
        try:
            # outside the lock: the import may register classes (and take the lock) itself
            module = importlib.import_module(module_name)
        except ImportError as exc:
            raise ImportError(f"{self.kind} '{name}': cannot import entry point {target!r}: {exc}") from exc
        with self._lock:
            current = self._entries[name]
            if not isinstance(current, str):
                return current
            obj = module
            try:
                for part in attr.split("."):
                    obj = getattr(obj, part)
            except AttributeError:
                raise ImportError(f"{self.kind} '{name}': entry point {target!r} names no attribute of "
                                  f"{module_name}") from None
            if self.set_name:
                obj.name = name
            self._entries[name] = obj
            return obj


def _spec_of(cls) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


# --- the registries -----------------------------------------------------------------------

LAWS = Registry("avoidance law", "avoidance.law", {
    "paper": "reformation.avoidance.sign_laws:PaperLaw",
    "corrected": "reformation.avoidance.sign_laws:CorrectedLaw",
    "none": "reformation.avoidance.sign_laws:NoAvoidance",
    "apf": "reformation.avoidance.apf:PotentialFieldLaw",
    "cbf": "reformation.avoidance.cbf:BarrierLaw",
    "orca": "reformation.avoidance.orca:ORCALaw",
}, set_name=True, dataclasses_only=True)

DYNAMICS = Registry("dynamics", "agents.dynamics", {
    "single_integrator": "reformation.dynamics.single_integrator:SingleIntegrator",
    "unicycle": "reformation.dynamics.unicycle:Unicycle",
    "double_integrator": "reformation.dynamics.double_integrator:DoubleIntegrator",
}, set_name=True, dataclasses_only=True)


# --- avoidance laws (re-exported by reformation.avoidance) ------------------------------------


def register(name: str):
    """Class decorator registering an avoidance law as ``name`` (sets ``cls.name``)."""
    return LAWS.register(name)


def unregister(name: str) -> None:
    """Remove the avoidance law registered as ``name`` (not a built-in)."""
    LAWS.unregister(name)


def law_names() -> list[str]:
    return LAWS.names()


def law_class(name: str) -> type:
    return LAWS.get(name)


def make_law(name: str, params: dict | None = None, *, path: str = "avoidance"):
    """Build law ``name`` from a parameter table, validating each field."""
    return build(law_class(name), params or {}, path, context=f" for law '{name}'")


def switch_law(table: dict, name: str) -> dict:
    """The avoidance table for law ``name``.

    Parameters carry over only between laws of one family (class attribute ``family``,
    e.g. ``paper`` and ``corrected`` share ``"sign"``), where a shared name means the same
    thing; otherwise the new law starts from its own defaults (``gain`` of ``paper`` is
    not ``gain`` of ``apf``).
    """
    cls = law_class(name)
    old = table.get("law", "paper")
    same_family = old in LAWS and getattr(LAWS.get(old), "family", old) == getattr(cls, "family", name)
    if not same_family or not dataclasses.is_dataclass(cls):
        return {"law": name}
    accepted = {f.name for f in dataclasses.fields(cls)}
    return {"law": name, **{k: v for k, v in table.items() if k in accepted}}


# --- plugin modules ----------------------------------------------------------------------------

_PLUGIN_MODULES: list[str] = []


def add_plugin_module(name: str) -> None:
    """Record a module imported for its registrations (``reformation --plugin``), so that
    worker processes of a study import it too (:mod:`reformation.studies.engine`)."""
    if name not in _PLUGIN_MODULES:
        _PLUGIN_MODULES.append(name)


def plugin_modules() -> tuple[str, ...]:
    """The modules recorded by :func:`add_plugin_module`, in import order."""
    return tuple(_PLUGIN_MODULES)
