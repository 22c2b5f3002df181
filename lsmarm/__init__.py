"""lsmarm: liquid state machines of LIF neurons that learn to drive robot arms.

A reproduction suite for R. de Azambuja's thesis "Action Learning Experiments Using Spiking Neural
Networks and Humanoid Robots". One network description (:class:`lsmarm.liquid.LiquidSpec`) runs on
several simulators behind one protocol (:mod:`lsmarm.backends`).

Units throughout: time in ms, voltage in mV, current in nA, capacitance in nF, lengths in m, angles
in rad, unless a docstring says otherwise.
"""

__version__ = "0.1.0"
