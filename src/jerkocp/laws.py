"""``jerkocp.laws``: the paper's closed-form motion laws (see :mod:`jerkocp.paper.laws`)."""

from .paper.laws import MotionLaw, cubic, minimum_jerk, quintic, trigonometric

__all__ = ["MotionLaw", "trigonometric", "cubic", "quintic", "minimum_jerk"]
