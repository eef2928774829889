"""The MuJoCo plant's per-physics-step machinery: the compiled period loop (:mod:`.loop`) and
the RK4 stage coupling (:mod:`.stages` and its compiled callback)."""
