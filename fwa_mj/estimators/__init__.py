"""Estimators (docs/design.md §13): components between the sensors and the controller.

Built-ins: ``truth`` (:mod:`.truth`), ``complementary`` (Mahony attitude, :mod:`.complementary`)
and ``kf`` (Mahony attitude with a linear Kalman filter for position and velocity, :mod:`.kf`).
A user's estimator registers with :func:`fwa_mj.registry.register_estimator`.
"""
