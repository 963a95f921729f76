"""fingersim: Modelica/FMU co-simulation components for prosthetic and human fingers.

Each model is defined once, symbolically with CasADi (:mod:`fingersim.models`),
and exported from that definition to native-C FMUs (FMI 2.0 and 3.0, Model
Exchange and Co-Simulation) and to a Modelica package.
"""

__version__ = "0.1.0"
