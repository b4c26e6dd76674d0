"""Formats other tools use: the robometrics / cuRobo problem format (:mod:`harness.interop.robometrics`)."""
