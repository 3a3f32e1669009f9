"""Whole-body controllers: the paper's analytic controller and the QP controller."""

from .base import STATUSES, Command, Controller, available_controllers, make_controller, register

__all__ = ["STATUSES", "Command", "Controller", "available_controllers", "make_controller", "register"]
