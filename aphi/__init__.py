"""aphi: the closed loop in-process, the experiments, the graph tools and the command line.

The top of the import graph: it takes the controllers (aphi_control) and the simulator
(aphi_sim) together; nothing below imports it.
"""
