"""squeeze-onboard: companion-computer software for the SQUEEZE spring-augmented quadrotor.

Conventions used everywhere in this package (stated once, here):

* SI units and radians inside; degrees only at the edges (config keys ending in ``_deg``, CLI, plots).
* World frame NED (north, east, down), body frame FRD (forward, right, down), origin at the CG.
  The paper's inertial frame {i1, i2, i3} has i3 pointing down (``m g e3 - f R e3``), so it is NED;
  its body frame {b1, b2, b3} is FRD.
* Quaternions are ``(w, x, y, z)`` and rotate body (FRD) vectors into the world (NED) frame.
* The paper's {q1, q2, q3} geometry frame is parallel to FRD with origin at the geometric centre.
"""

__version__ = "0.1.0"
