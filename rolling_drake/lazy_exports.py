"""Package re-exports loaded on first use (PEP 562), so importing a package for one light
module (e.g. `rolling_drake.diagrams.dynamic_rolling`) does not load every heavy one (the
MultibodyPlant arm, scipy's integrators, LCM)."""

import importlib


def lazy_exports(package: str, exports: dict[str, tuple[str, ...]]):
    """(__getattr__, __dir__, __all__) for a package re-exporting names from its modules.

    Args:
        package: the package's name (its __name__).
        exports: module name (relative to the package) -> the names it exports.
    """
    where = {name: module for module, names in exports.items() for name in names}

    def __getattr__(name: str):
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{module}"), name)

    names = sorted(where)
    return __getattr__, lambda: names, names
