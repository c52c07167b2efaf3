"""Example third-party graspkit representation plugin (see README.md)."""

from graspkit_quaternion_example.codec import QuaternionRepresentation

__all__ = ["QuaternionRepresentation"]
