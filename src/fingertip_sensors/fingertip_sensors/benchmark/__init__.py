"""Benchmarks that print figures and assert nothing: the drivers at 1 kHz (``drivers``) and bag
replay fidelity (``replay``), with the out-of-process raw subscriber they measure with (``probe``)."""

__all__ = ["drivers", "probe", "replay"]
