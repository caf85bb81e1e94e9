"""help() for TemplateSystem plants: their constructor signature and docstring.

A `@TemplateSystem.define` class gets a generic `__init__(*args, **kwargs)` (Drake's
`system_init`) and the template object an empty docstring, so help() showed neither the
constructor's arguments nor the ports.
"""

from __future__ import annotations

import inspect


def document_template_system(template) -> None:
    """Gives a TemplateSystem and each of its instantiations the default instantiation's class
    docstring, and each instantiation's `__init__` the signature of its `_construct` (without
    `converter`), so help(Plant) and help(Plant_) show the arguments and the ports.

    Args:
        template: the object `@TemplateSystem.define(...)` returned (e.g. KinematicRollingPlant_).
    """
    doc = template[None].__doc__
    template.__doc__ = doc
    for param in template.param_list:
        cls = template[param]
        signature = inspect.signature(cls._construct)
        parameters = [p for name, p in signature.parameters.items() if name != "converter"]
        init = cls.__init__
        init.__signature__ = signature.replace(parameters=parameters)
        init.__doc__ = doc
        init.__name__, init.__qualname__ = "__init__", f"{cls.__qualname__}.__init__"
