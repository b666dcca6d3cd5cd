"""Controllers behind one step API (see :mod:`omnihinf.controllers.base`)."""

from .base import Controller, check_controller
from .hinf import HInfController, feedforward_torque

__all__ = ["Controller", "HInfController", "check_controller", "feedforward_torque"]
