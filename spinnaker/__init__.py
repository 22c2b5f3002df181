"""SpiNNaker layer of lsmarm (issue 7): a fixed-point network description, its export, a bit-level
emulator of sPyNNaker 7.4.1's IF_curr_exp tick, a PyNN script writer and the portability study.

- :mod:`spinnaker.description`: the versioned description format (JSON manifest + ``.npy`` arrays in a
  folder), the host's s16.15 conversion, the constants the chip derives, synaptic words, the loader.
- :mod:`spinnaker.export`: :func:`~spinnaker.export.export` from LiquidSpecs and trained readouts.
- :mod:`spinnaker.emulator`: the integer tick (readable numpy core and the C++ core of
  ``lsmarm._kernel``) and :class:`~spinnaker.emulator.SpinnakerBackend` (backend ``"spinnaker"``).
- :mod:`spinnaker.pynn_export`: a standalone PyNN 0.13 script for sPyNNaker.
- :mod:`spinnaker.study`: ``make spinnaker`` / ``make export``.

Facts: ../shared/reference/SPINNAKER.md and FACTS.md section 7.
"""

FORMAT_VERSION = 1
