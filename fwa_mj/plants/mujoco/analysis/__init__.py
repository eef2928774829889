"""Analyses on the MuJoCo plant held in a virtual wind tunnel: the flapping mode's wrench map
and allocator (:mod:`.tunnel`), the trim report (:mod:`.trim`), the flight envelope
(:mod:`.envelope`) and the pitch balance (:mod:`.balance`)."""
