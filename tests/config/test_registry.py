"""config/registry.py: name -> class, built-ins as lazy entry points, did-you-mean lookups."""

from __future__ import annotations

import ast
import dataclasses
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from reformation import avoidance
from reformation.config import registry
from reformation.config.registry import DYNAMICS, LAWS, Registry
from reformation.config.validation import InputError

CONFIG = Path(registry.__file__).resolve().parent
BUILTIN_LAWS = ["apf", "cbf", "corrected", "none", "orca", "paper"]


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    """A fresh registry whose entry points name modules of a temporary package ``plugpkg``:
    ``alpha`` registers its class itself (as the avoidance laws do), ``beta`` does not."""
    pkg = tmp_path / "plugpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "reg.py").write_text(textwrap.dedent("""
        from reformation.config.registry import Registry
        REG = Registry("widget", "widgets.kind", {"alpha": "plugpkg.alpha:Alpha", "beta": "plugpkg.beta:Beta"},
                       set_name=True)
    """))
    (pkg / "alpha.py").write_text(textwrap.dedent("""
        from plugpkg.reg import REG

        @REG.register("alpha")
        class Alpha:
            pass
    """))
    (pkg / "beta.py").write_text("class Beta:\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    for mod in [m for m in sys.modules if m == "plugpkg" or m.startswith("plugpkg.")]:
        monkeypatch.delitem(sys.modules, mod)
    yield
    for mod in [m for m in sys.modules if m == "plugpkg" or m.startswith("plugpkg.")]:
        del sys.modules[mod]


def test_entry_points_are_loaded_on_first_lookup_only(plugin):
    from plugpkg.reg import REG

    assert REG.names() == ["alpha", "beta"]                  # known before anything is imported
    assert "plugpkg.alpha" not in sys.modules and "plugpkg.beta" not in sys.modules
    assert not REG.is_loaded("alpha") and REG.entry_point("alpha") == "plugpkg.alpha:Alpha"
    cls = REG.get("alpha")
    assert "plugpkg.alpha" in sys.modules and "plugpkg.beta" not in sys.modules
    assert cls is sys.modules["plugpkg.alpha"].Alpha and cls.name == "alpha" and REG.is_loaded("alpha")
    beta = REG.get("beta")                                   # no self-registration: read from the module
    assert beta is sys.modules["plugpkg.beta"].Beta and beta.name == "beta"
    assert REG.get("beta") is beta and REG.entry_point("beta") == "plugpkg.beta:Beta"


def test_importing_the_module_first_gives_the_same_answers(plugin):
    import plugpkg.alpha  # registers itself, resolving its entry point
    from plugpkg.reg import REG

    assert REG.is_loaded("alpha") and REG.get("alpha") is plugpkg.alpha.Alpha
    assert REG.names() == ["alpha", "beta"]


def test_a_name_is_registered_once(plugin):
    from plugpkg.reg import REG

    REG.get("alpha")

    class Other:
        pass

    with pytest.raises(ValueError, match=r"^widget 'alpha' is already registered$"):
        REG.register("alpha")(Other)
    with pytest.raises(ValueError, match=r"^widget 'beta' is already registered$"):
        REG.register("beta")(Other)                          # not the class its entry point names
    with pytest.raises(ValueError, match=r"^widget 'beta' is already registered$"):
        REG.add("beta", "plugpkg.other:Beta")
    REG.register("gamma")(Other)
    assert REG.names() == ["alpha", "beta", "gamma"] and REG.get("gamma") is Other and Other.name == "gamma"


def test_unknown_name_did_you_mean_with_the_field():
    reg = Registry("widget", "widgets.kind", {"alpha": "x.y:Alpha", "beta": "x.y:Beta"})
    with pytest.raises(InputError) as err:
        reg.get("alpah")
    assert str(err.value) == "widgets.kind must be one of alpha, beta; got 'alpah'; did you mean 'alpha'?"
    with pytest.raises(InputError) as err:
        reg.check_name(7, "tables[0].kind")
    assert str(err.value) == "tables[0].kind must be one of alpha, beta; got 7"
    assert reg.check_name("beta") == "beta" and "beta" in reg and ["x"] not in reg


def test_bad_entry_points():
    with pytest.raises(ValueError, match=r"^widget 'a': entry point must be 'module:Attribute'; got 'nomodule'$"):
        Registry("widget", "w", {"a": "nomodule"})
    reg = Registry("widget", "w", {"a": "reformation_no_such_module.x:A", "b": "reformation.config.registry:Nope"})
    with pytest.raises(ImportError, match=r"^widget 'a': cannot import entry point 'reformation_no_such_module.x:A'"):
        reg.get("a")
    with pytest.raises(ImportError, match=r"^widget 'b': entry point 'reformation.config.registry:Nope' names no "
                                          r"attribute of reformation.config.registry$"):
        reg.get("b")


# --- the two registries ------------------------------------------------------------------


def test_laws_built_in_entry_points_name_the_registered_classes():
    assert LAWS.names() == BUILTIN_LAWS == sorted(avoidance.law_names())
    for name in BUILTIN_LAWS:
        cls = avoidance.law_class(name)
        assert cls is LAWS.get(name) and cls.name == name
        assert LAWS.entry_point(name) == f"{cls.__module__}:{cls.__qualname__}"


def test_avoidance_re_exports_the_registry_functions():
    for name in ("register", "law_names", "law_class", "make_law", "switch_law"):
        assert getattr(avoidance, name) is getattr(registry, name)
    with pytest.raises(ValueError, match=r"^avoidance law 'paper' is already registered$"):
        avoidance.register("paper")(type("Again", (), {}))
    assert avoidance.law_class("paper").__name__ == "PaperLaw"


def test_unknown_law_message_is_unchanged():
    with pytest.raises(InputError) as err:
        avoidance.law_class("orcaa")
    assert str(err.value) == ("avoidance.law must be one of apf, cbf, corrected, none, orca, paper; got 'orcaa'; "
                              "did you mean 'orca'?")


def test_dynamics_registry_declares_the_three_models():
    assert DYNAMICS.names() == ["double_integrator", "single_integrator", "unicycle"]
    assert {n: DYNAMICS.entry_point(n) for n in DYNAMICS.names()} == {
        "single_integrator": "reformation.dynamics.single_integrator:SingleIntegrator",
        "unicycle": "reformation.dynamics.unicycle:Unicycle",
        "double_integrator": "reformation.dynamics.double_integrator:DoubleIntegrator",
    }
    with pytest.raises(InputError) as err:
        DYNAMICS.check_name("unicycel")
    assert str(err.value) == ("agents.dynamics must be one of double_integrator, single_integrator, unicycle; "
                              "got 'unicycel'; did you mean 'unicycle'?")


def test_config_imports_no_algorithm():
    """No module of reformation.config imports a layer above it (statically: the registry
    loads the laws through importlib, by name)."""
    above = ("avoidance", "topology", "sim", "outputs", "studies", "cli", "dynamics", "metrics")
    for path in CONFIG.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            for name in names:
                assert not any(name == f"reformation.{a}" or name.startswith(f"reformation.{a}.") for a in above), \
                    f"{path.name} imports {name}"


_PROBE = """
import json, sys
{first}
from reformation.config.registry import LAWS, law_class, law_names
print(json.dumps({{"names": law_names(),
                  "classes": {{n: law_class(n).__module__ + ":" + law_class(n).__qualname__ for n in law_names()}},
                  "names_set": {{n: law_class(n).name for n in law_names()}}}}))
"""


@pytest.mark.parametrize("first", ["import reformation.config.scenario", "import reformation.avoidance",
                                   "import reformation.avoidance.orca", "import reformation.config.registry"])
def test_same_answers_whichever_module_is_imported_first(first):
    out = subprocess.run([sys.executable, "-c", _PROBE.format(first=first)], capture_output=True, text=True, check=True)
    got = json.loads(out.stdout)
    assert got["names"] == BUILTIN_LAWS
    assert got["classes"] == {n: LAWS.entry_point(n) for n in BUILTIN_LAWS}
    assert got["names_set"] == {n: n for n in BUILTIN_LAWS}


def test_config_alone_loads_a_file_and_refuses_a_bad_law_parameter():
    code = textwrap.dedent("""
        from reformation.config.scenario import load_scenario
        from reformation.config.validation import InputError
        try:
            load_scenario("paper-linear", {"avoidance.gain": -0.5})
        except InputError as exc:
            print(exc)
        try:
            load_scenario("paper-linear", {"avoidance.protection_radus": 0.5})
        except InputError as exc:
            print(exc)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    valid = ", ".join(f.name for f in dataclasses.fields(avoidance.law_class("paper")))
    assert out.stdout.splitlines() == [
        "avoidance.gain must be > 0; got -0.5",
        f"unknown key 'avoidance.protection_radus' in override 'avoidance.protection_radus' for law 'paper'; "
        f"did you mean 'protection_radius'? (valid: {valid})",
    ]


def test_dynamics_entry_points_resolve_to_the_dynamics_package():
    pytest.importorskip("reformation.dynamics.unicycle")
    for name in DYNAMICS.names():
        cls = DYNAMICS.get(name)
        assert f"{cls.__module__}:{cls.__qualname__}" == DYNAMICS.entry_point(name) and cls.name == name
