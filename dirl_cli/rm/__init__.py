"""Reward machines compiled from SPECTRL specifications (no torch, no gymnasium)."""

from dirl_cli.rm.build import compile_machine
from dirl_cli.rm.machine import LOOP, LOSS, PROGRESS, RewardMachine, Transition

__all__ = ["LOOP", "LOSS", "PROGRESS", "RewardMachine", "Transition", "compile_machine"]
