"""The Franka Panda hand as boxes in the grasp frame (TCP at the origin, z approach, y closing).

Numbers from pybullet_data's ``franka_panda/panda.urdf`` and its collision meshes
(``meshes/collision/hand.obj``, ``finger.obj``, ``link7.obj``), measured from the mesh vertices:

* ``panda_grasptarget_hand``: the TCP is 0.105 m along the hand's z from the ``panda_hand`` origin;
* ``panda_finger_joint1/2``: the fingers slide along +-y from z = 0.0584 (hand frame), 0 to 0.04 m
  each (opening 0.08 m);
* ``finger.obj`` (finger frame, z from the joint): 0.0538 m long, so the fingertips are 0.0072 m
  beyond the TCP; the pad (z 0.036-0.0538, about 1.8 cm long) is 0.0143 m thick with its face on
  the finger's inner plane, |x| <= 0.0088 (1.75 cm wide); the base (z 0-0.036) is 0.0105 m
  half-wide, set back 2.5 mm from the pad face, out to 0.0264 m;
* ``hand.obj`` (hand frame): |x| <= 0.0316, y -0.104..0.1004, z -0.0259..0.066 (the palm, 0.2 m
  across the closing direction, behind the fingers);
* ``link7.obj`` ends 0.107 m before ``panda_link8`` (= the hand origin, turned by -45 deg about
  z): its last 5.5 cm (link7 z 0.052-0.107), |x|, |y| in -0.044..0.081, is x +-0.088, y
  -0.062..0.115 in the hand frame -- the wrist box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PandaHand", "PANDA_HAND"]

_TCP = 0.105  # panda_grasptarget_hand: TCP z in the hand frame
_FINGER_JOINT = 0.0584  # panda_finger_joint1/2 origin z in the hand frame


def _hand_z(z: float) -> float:
    """A hand-frame z as a TCP-frame z."""
    return z - _TCP


@dataclass(frozen=True)
class PandaHand:
    """The Panda hand's geometry in the grasp (TCP) frame, metres.

    Attributes:
        opening: the pad faces' distance fully open (2 x the finger joints' 0.04 m limit).
        pad_half_width: the pads' half extent along x (the closing region's |x|).
        pad_z: (min, max) z of the pads (the closing region's z range).
        fingertip_z: z of the fingertips (beyond the TCP along the approach).
    """

    opening: float = 0.08
    pad_half_width: float = 0.0088
    pad_z: tuple[float, float] = (_hand_z(_FINGER_JOINT + 0.036), _hand_z(_FINGER_JOINT + 0.0538))
    fingertip_z: float = _hand_z(_FINGER_JOINT + 0.0538)

    def boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """The hand fully open: (B, 6) boxes ``[lo_x, lo_y, lo_z, hi_x, hi_y, hi_z]`` in the TCP frame
        and (B,) int32 finger signs (+1 the +y finger, -1 the -y finger, 0 palm and wrist)."""
        half = self.opening / 2
        base_z = (_hand_z(_FINGER_JOINT), self.pad_z[0])
        rows, fingers = [], []
        for sign in (1, -1):
            # pad and base of one finger, mirrored for the -y finger (finger.obj, URDF rpy 0 0 pi)
            for hx, (y0, y1), (z0, z1) in (
                (self.pad_half_width, (half, half + 0.0143), self.pad_z),
                (0.0105, (half + 0.0025, half + 0.0264), base_z),
            ):
                lo_y, hi_y = (y0, y1) if sign > 0 else (-y1, -y0)
                rows.append([-hx, lo_y, z0, hx, hi_y, z1])
                fingers.append(sign)
        rows.append([-0.0316, -0.104, _hand_z(-0.0259), 0.0316, 0.1004, _hand_z(0.066)])  # palm
        rows.append([-0.088, -0.062, _hand_z(-0.055), 0.088, 0.115, _hand_z(-0.0259)])  # wrist (link7)
        fingers += [0, 0]
        return np.asarray(rows, dtype=np.float64), np.asarray(fingers, dtype=np.int32)


#: The hand every grasp is planned for.
PANDA_HAND = PandaHand()
