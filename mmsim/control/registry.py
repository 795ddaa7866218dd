"""The one place that turns `--controller` and `--ik` choices into objects, and says what went wrong.

A controller is named (`guarded`, `paper`, `printed`, and the baselines `resolved_rate`, `whole_body_mink`)
or referenced as `MODULE:CLASS`, where MODULE is a
dotted module name (looked for in the current folder first, then the installed packages) or a path to a
`.py` file, and CLASS a subclass of `mmsim.control.Controller`. Every problem is a `UsageError` with one
line (the command line exits with 2).
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import os
import sys
from pathlib import Path

from mmsim.control.api import Controller
from mmsim.control.guarded import GuardedController
from mmsim.control.ik import AnalyticIK, ComparedIK, IKStrategy
from mmsim.control.paper import PaperController, PrintedController
from mmsim.errors import UsageError

CONTROLLERS: dict[str, type[Controller]] = {
    "guarded": GuardedController, "paper": PaperController, "printed": PrintedController}
IK_NAMES = ("analytic", "mink", "both")
# The baselines' short names, imported only when named (the mink one needs MuJoCo, which this module does not).
BASELINES = {"resolved_rate": "mmsim.control.resolved_rate:ResolvedRateController",
             "whole_body_mink": "mmsim.control.whole_body_mink:WholeBodyMinkController"}


def controller_class(spec: str | type[Controller]) -> type[Controller]:
    """The controller class a name, a `MODULE:CLASS` reference or a class stands for."""
    if isinstance(spec, type):
        if not issubclass(spec, Controller):
            raise UsageError(f"controller {spec.__name__} is not a subclass of mmsim.control.Controller")
        return spec
    if spec in CONTROLLERS:
        return CONTROLLERS[spec]
    spec = BASELINES.get(spec, spec)
    if ":" not in spec:
        raise UsageError(f"unknown controller {spec!r}; one of {', '.join((*CONTROLLERS, *BASELINES))} or MODULE:CLASS "
                         "(a subclass of mmsim.control.Controller)")
    module_name, _, class_name = spec.rpartition(":")
    module = _import(module_name, spec)
    cls = getattr(module, class_name, None)
    if cls is None:
        found = sorted(n for n, v in vars(module).items() if inspect.isclass(v) and issubclass(v, Controller)
                       and v.__module__ == module.__name__)
        raise UsageError(f"controller {spec}: module {module_name!r} has no {class_name!r}; its controllers: "
                         f"{', '.join(found) or 'none'}")
    if not (inspect.isclass(cls) and issubclass(cls, Controller)) or inspect.isabstract(cls):
        raise UsageError(f"controller {spec}: {class_name} is not a concrete subclass of mmsim.control.Controller")
    return cls


def controller_name(spec: str | type[Controller]) -> str:
    """What the summary calls the controller: its name, or MODULE:CLASS."""
    if isinstance(spec, str):
        return spec
    for name, cls in CONTROLLERS.items():
        if cls is spec:
            return name
    reference = f"{spec.__module__}:{spec.__qualname__}"
    return next((name for name, ref in BASELINES.items() if ref == reference), reference)


def _import(module_name: str, spec: str):
    if module_name.endswith(".py") or os.sep in module_name:
        path = Path(module_name).resolve()
        if not path.is_file():
            raise UsageError(f"controller {spec}: file {module_name} not found")
        key = f"mmsim_user_{abs(hash(str(path)))}"
        if key in sys.modules:
            return sys.modules[key]
        loader_spec = importlib.util.spec_from_file_location(key, path)
        if loader_spec is None or loader_spec.loader is None:  # not a Python source file (no loader for it)
            raise UsageError(f"controller {spec}: {module_name} is not a Python file (MODULE.py:CLASS)")
        module = importlib.util.module_from_spec(loader_spec)
        sys.modules[key] = module
        try:
            loader_spec.loader.exec_module(module)
        except Exception as err:  # the user's module failed to import: say where, in one line
            del sys.modules[key]
            raise UsageError(f"controller {spec}: importing {module_name} failed: {type(err).__name__}: {err}") from None
        return module
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())  # like `python -m`: the user's own modules in the current folder
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as err:
        if err.name and module_name.startswith(err.name):
            raise UsageError(f"controller {spec}: no module named {err.name!r} (looked in the current folder and "
                             "the installed packages)") from None
        raise UsageError(f"controller {spec}: importing {module_name} failed: {err}") from None
    except Exception as err:
        raise UsageError(f"controller {spec}: importing {module_name} failed: {type(err).__name__}: {err}") from None


def portable_spec(spec: str | type[Controller]) -> str | type[Controller]:
    """The controller reference to hand to worker processes: a file path made absolute."""
    if isinstance(spec, str) and ":" in spec:
        module, _, cls = spec.rpartition(":")
        if module.endswith(".py") or os.sep in module:
            return f"{Path(module).resolve()}:{cls}"
    return spec


def check_ik(name: str) -> str:
    if name not in IK_NAMES:
        raise UsageError(f"unknown IK {name!r}; one of {', '.join(IK_NAMES)}")
    return name


def make_ik(name: str, model, robot, ctrl_dt: float) -> IKStrategy:
    """The IK strategy `--ik name` stands for, on the robot's model (mink poses its own copy of it)."""
    check_ik(name)
    analytic = AnalyticIK(robot.geometry)
    if name == "analytic":
        return analytic
    from mmsim.control.ik_mink import MinkIK

    mink = MinkIK(model, robot, ctrl_dt)
    return mink if name == "mink" else ComparedIK(analytic, mink)
