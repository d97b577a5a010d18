"""The fault-injection harness of the graph tests: the injector node (`injector`), run as
its own process, and the graph, probe and bag reading the scenarios use (`graph`)."""

__all__ = ["graph", "injector"]
