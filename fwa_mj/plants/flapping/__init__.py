"""The flapping actuation's own component folder (docs/design.md §12), shared by both plants.

A controller asks for a body wrench (F_B, M_B). An ornithopter has no motors that give it: it
has a flap drive (frequency f, amplitude per side A_L, A_R) and an elevator and a rudder. This
folder maps the demand to those five settings (:mod:`.settings`) through the *cycle-averaged
wrench map* ``W(v_air_B, u)`` (:mod:`.wrench_map`): the mean aerodynamic force and moment over
one wingbeat with the body held in a steady airflow, from the plant's own aerodynamic kernel
(a virtual wind tunnel, :mod:`fwa_mj.plants.mujoco.analysis.tunnel`), cached on disk
(:mod:`.cache`), and a bounded weighted least-squares allocator (:mod:`.allocator`).

Nothing here imports a plant: the wind tunnel that builds the map is the MuJoCo plant's.
"""
