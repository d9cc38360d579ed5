# SPDX-License-Identifier: BSD-3-Clause
"""Crash-severity metrics of a vehicle deceleration pulse, exact for the piecewise-linear interpolant.

- ``hic``: the head injury criterion (HIC15, HIC36) and its sample-window reference;
- ``clip``: continuous and cumulative clip levels (the 3 ms clip);
- ``olc``: the occupant load criterion;
- ``asi``: the acceleration severity index (EN 1317-1), standard gravity;
- ``kinematics``: a simulated body's forward pulse, exact velocity and displacement of the interpolant;
- ``interpolant``: running integrals and quadratic roots;
- ``report``: :func:`severity`, every metric of ``SEVERITY_KEYS`` on its own filtered signal.

Conventions
-----------
- The input is the vehicle's longitudinal acceleration ``a(t)`` [m/s^2] along its forward axis (NHTSA X
  axis: a frontal crash pulse is negative), sampled at times ``t`` [s] with ``t = 0`` at first contact.
- ``impact_speed`` ``v0 >= 0`` [m/s] is the speed toward the obstacle at ``t = 0``.
- Velocity ``v(t) = v0 + int_0^t a`` [m/s]; displacement toward the obstacle ``x(t) = int_0^t v`` [m] (the
  crush for a rigid-barrier test). Deceleration ``d = -a``.
- Samples before ``t = 0`` are used only by the filters (and by the caller's bias removal, see
  :func:`solver.remove_bias`); integration starts at the sample at ``t = 0``, which is interpolated and
  inserted when ``t = 0`` is not a sample.
- Every metric works on the piecewise-linear interpolant of its input samples, on any non-decreasing grid
  (a repeated time is a jump). Filtering needs a uniform grid.

The solver's own bodies are positive rearward (the direction of the applied force): a simulated body's
forward acceleration is ``-acceleration`` and its impact speed ``-velocity[0]``; :func:`forward_pulse`
makes that mapping.
"""
