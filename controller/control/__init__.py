"""Joint controllers behind one interface (:class:`Controller`), selectable by name.

``make_controller(name, model, profile, **options)`` builds one of ``CONTROLLERS``
("paper-fuzzy", "fuzzy-pd", "pid", "gpc"); see :mod:`controller.control.registry` and
docs/controllers.md.
"""

from controller.control.base import ControlInput, Controller
from controller.control.registry import BEST_CONTROLLER, CONTROLLERS, make_controller

__all__ = ["BEST_CONTROLLER", "CONTROLLERS", "ControlInput", "Controller", "make_controller"]
