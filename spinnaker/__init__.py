"""SpiNNaker layer of lsmarm: a fixed-point network description, its export, a bit-level emulator of
sPyNNaker 7.4.1's IF_curr_exp tick and a PyNN script writer.

- :mod:`spinnaker.description`: the versioned description format (JSON manifest + ``.npy`` arrays in a
  folder), the host's s16.15 conversion, the constants the chip derives, synaptic words, the loader.
- :mod:`spinnaker.export`: :func:`~spinnaker.export.export` from LiquidSpecs and trained readouts.
- :mod:`spinnaker.emulator`: the integer tick (readable numpy core and the C++ core of
  ``lsmarm._kernel``) and :class:`~spinnaker.emulator.SpinnakerBackend`, registered as backend
  ``"spinnaker"`` through the ``lsmarm.backends`` entry-point group (pyproject.toml).
- :mod:`spinnaker.pynn_export`: a standalone PyNN 0.13 script for sPyNNaker.

The portability study that uses them is an experiment like the chapters: :mod:`chapters.portability`
(``make spinnaker``, ``make export``). The sPyNNaker facts this layer follows are documented in the
modules' docstrings (sPyNNaker 7.4.1 and spinn_common 7.4.1).
"""

FORMAT_VERSION = 1
