"""
The reference state between plans: ROS-free helpers used by the node.

The node keeps its reference as 3-vectors (x, y, z; unused axes zero, as
published in Twist and PoseStamped). A plan of ``dim`` axes uses the first
``dim`` components; changing dimension is allowed when the dropped axes are
at rest at zero, so the published stream never jumps.
"""

import numpy as np

# Coordinates (m, m/s, m/s^2) closer to zero than this count as zero.
ZERO_TOLERANCE = 1e-12


def pad3(vector):
    """Return ``vector`` (1 to 3 values) as a 3-vector, missing axes zero."""
    result = np.zeros(3)
    values = np.asarray(vector, dtype=float)
    result[:values.shape[0]] = values
    return result


def project(vector3, dim, what):
    """Return the first ``dim`` components, or raise ValueError if others are not zero."""
    dropped = np.asarray(vector3[dim:], dtype=float)
    if np.any(np.abs(dropped) > ZERO_TOLERANCE):
        axes = 'xyz'[dim:]
        shown = ', '.join(f'{a}={v:g}' for a, v in zip(axes, dropped))
        raise ValueError(f'a {dim}-axis plan would drop {shown} of the {what}')
    return np.array(vector3[:dim], dtype=float)
