"""Grasp candidates (local graspable points) and their ranking (the seed's GPS, eqs. 7-10).

Not built yet: the stage exists so that the layout and the data flow are fixed.
"""
