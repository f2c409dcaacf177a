"""
Tools around the nodes.

Recording, plots and the plot command, trial metrics, the admittance
simulator, the demo and the closed loop.
"""
