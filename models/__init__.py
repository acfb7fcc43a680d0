"""Physics of the dual-Stewart cell: geometry, kinematics (and later dynamics, actuators, coupling).

Nothing in this package knows about controllers.
"""
